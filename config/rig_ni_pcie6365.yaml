# The thesis rig: NI PCIe-6365 (X series), linear encoder, three SSI P51 pressure sensors, four
# MAC 34B valves through a valve driver (DO high = energised). Loaded by
# pneumatic_servo.hardware.config.load_rig. Every number is {value, unit, source}, SI, pressures
# absolute, positions in the thesis frame of the cylinder config (Va = Aa*y).
# To use another NI card: change daq.device and the channel/terminal/line names (check the
# card's pinout and its counter's default encoder terminals in NI MAX), keep the scales.
name: rig_ni_pcie6365
description: HFC rig of the thesis (notes.md, "The rig") on an NI PCIe-6365
backend: nidaqmx
cylinder: hfc
rate: {value: 1000.0, unit: Hz, source: 'notes.md rig / thesis 5.2.1: controlled at 1 kHz'}
daq:
  device: Dev1
  # auto: hardware-timed single-point at `rate` if the device accepts it, else software-timed
  timing: auto
  encoder:
    counter: Dev1/ctr0
    a_input: /Dev1/PFI8    # X series default CTR 0 A (SRC) terminal
    b_input: /Dev1/PFI10   # X series default CTR 0 B (AUX) terminal
    decoding: X4
    resolution: {value: 1.0e-05, unit: m, source: 'notes.md rig: linear encoder, 0.01 mm resolution (one count after X4 decoding)'}
    direction: {value: 1, unit: '1', source: 'assumption: counts increase as the piston moves towards chamber B (y grows); set -1 if a move towards B reads negative'}
    offset: {value: 0.020372, unit: m, source: 'assumption: the piston rests against the chamber-A end stop when the counter starts, y = y_a0 = V_a0/Aa of config/hfc.yaml (20.372 mm)'}
  pressure:
    terminal_config: RSE   # 3-wire P51 sensors referenced to AI GND
    input_min: {value: 0.0, unit: V, source: 'P51-100-A-B-I36-5V output is 0.5-4.5 V: the DAQ input range is 0-5 V (the card picks its +-5 V range)'}
    input_max: {value: 5.0, unit: V, source: 'P51-100-A-B-I36-5V output is 0.5-4.5 V: the DAQ input range is 0-5 V'}
    chamber_a:
      channel: Dev1/ai0
      v_low: {value: 0.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 0.5 V at 0 psia'}
      v_high: {value: 4.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 4.5 V at 100 psia'}
      p_low: {value: 0.0, unit: Pa, source: 'SSI P51-100-A: 0 psia (absolute sensor)'}
      p_high: {value: 689475.7293168361, unit: Pa, source: 'SSI P51-100-A: 100 psia = 100 * 6894.757293168 Pa'}
      tolerance: {value: 0.1, unit: V, source: 'assumption: P51 total error band about +-1 % FS (0.04 V) plus noise; outside 0.4-4.6 V the sensor or its wiring is broken (an open input reads near 0 V)'}
    chamber_b:
      channel: Dev1/ai1
      v_low: {value: 0.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 0.5 V at 0 psia'}
      v_high: {value: 4.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 4.5 V at 100 psia'}
      p_low: {value: 0.0, unit: Pa, source: 'SSI P51-100-A: 0 psia (absolute sensor)'}
      p_high: {value: 689475.7293168361, unit: Pa, source: 'SSI P51-100-A: 100 psia = 100 * 6894.757293168 Pa'}
      tolerance: {value: 0.1, unit: V, source: 'assumption: as chamber_a'}
    supply:
      channel: Dev1/ai2
      v_low: {value: 0.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 0.5 V at 0 psia'}
      v_high: {value: 4.5, unit: V, source: 'SSI P51-100-A-B-I36-5V: 4.5 V at 100 psia'}
      p_low: {value: 0.0, unit: Pa, source: 'SSI P51-100-A: 0 psia (absolute sensor)'}
      p_high: {value: 689475.7293168361, unit: Pa, source: 'SSI P51-100-A: 100 psia = 100 * 6894.757293168 Pa'}
      tolerance: {value: 0.1, unit: V, source: 'assumption: as chamber_a'}
  valves:
    v1: Dev1/port0/line0   # fills chamber A
    v2: Dev1/port0/line1   # vents chamber A
    v3: Dev1/port0/line2   # fills chamber B
    v4: Dev1/port0/line3   # vents chamber B
safety:
  # hold: all valves de-energised (closed), the state the normally-closed MAC valves also take
  # on a power loss; vent: V2 + V4 open, both chambers exhaust (no stored energy, piston free)
  safe_state: hold
  watchdog_period: {value: 0.02, unit: s, source: 'assumption: 20 missed 1 kHz commands; above the slowest published DVMPC solve (8 ms, notes.md) so that a busy controller is not taken for a dead one, short enough that at 1 m/s the piston travels at most 20 mm unattended'}
  soft_limit: {value: 0.025, unit: m, source: 'assumption: 25 mm from either stroke end, outside the 222-422 mm multistep; leaves room to brake from about 1 m/s on the trapped air before the end cap'}
  max_speed: {value: 5.0, unit: m/s, source: 'assumption: about twice the highest speed the 600 kPa supply can give this 2.14 kg piston through the valves; a larger jump between samples is a lost or spurious count'}
  supply_min: {value: 450000.0, unit: Pa, source: 'assumption: 75 % of the 600 kPa absolute supply (config/hfc.yaml); below it the controllers lose the authority their gains assume'}
  stroke_margin: {value: 0.002, unit: m, source: 'assumption: 2 mm beyond either stroke end (200 counts); a reading further out cannot come from a correctly zeroed encoder on this cylinder (wrong offset, lost counts, wrong direction)'}
  stall_force: {value: 90.0, unit: N, source: 'assumption: net pneumatic force pa*Aa - pb*Ab - p0*(Aa - Ab) in the commanded direction 30 % above the HFC static friction at the pressure difference that gives it (56.7 N + 6.66e-5 N/Pa * 183 kPa = 69 N, config/hfc.yaml): a piston that is free must move; a full push from rest passes it after about 80 ms and peaks near 110 N while the piston moves (245 N against a stop)'}
  stall_time: {value: 0.05, unit: s, source: 'assumption: 50 ms with that force and not one count; a free 2.14 kg piston moves about 30 mm in that time (a 20 kg payload still 4 mm), so only a frozen encoder or a piston on an end stop reads still'}
  max_overruns: {value: 10, unit: '1', source: 'assumption: 10 consecutive periods longer than 1.5 periods (15 ms or more late in all): a controller that cannot keep up, not a single pre-emption spike (5 ms max measured by benchmarks/daq_loop.py)'}
  # required: the DAQ card's own watchdog timer drives the valve lines to safe_state when the
  # software stops feeding it (a killed or hung process); off: a card without one (wire an
  # external relay watchdog instead, README "The rig")
  hardware_watchdog: required
  hardware_watchdog_timeout: {value: 0.05, unit: s, source: 'assumption: 50 missed 1 kHz feeds: longer than the 20 ms software watchdog (which acts first while the process runs) and than pre-emption spikes, short enough that at 1 m/s the piston travels at most 50 mm after the software died'}
  # homing at start (hardware/homing.py): drive slowly to an end stop, detect it, zero there
  homing:
    required: true   # an incremental encoder: the count at start is not a position
    end: a
    speed: {value: 0.05, unit: m/s, source: 'assumption: 50 mm/s approach (brakes above it), slow enough that the piston stops on the end cap without a shock; the stroke takes 12 s at most'}
    stop_time: {value: 0.2, unit: s, source: 'assumption: 200 ms without a count while pushing above stall_force: four stall_times, so a slow approach is not taken for the stop'}
    min_travel: {value: 0.005, unit: m, source: 'assumption: 5 mm (500 counts) counted before the stop, or the routine cannot tell a stop from a frozen encoder'}
    timeout: {value: 20.0, unit: s, source: 'assumption: the full 600 mm stroke at 50 mm/s plus margin'}
