# Open-loop excitation experiments for identifying a cylinder (thesis 3.5, 3.6), run as
# "controllers" excite_random, excite_push and excite_endstop. Every leaf is {value, unit,
# source}; SI units. Band edges are fractions of the stroke above y_a0 (0 = the chamber-A end).
# Validated by pneumatic_servo.control.excitation.load_settings (ranges there).
excite_random:
  hold: {value: 0.03, unit: s, source: 'thesis 3.5: each random mode is held for the ZOH period, long enough to move the payload and short enough not to reach the stroke end (assumption: 30 ms moves the HFC a few mm)'}
  band_low: {value: 0.25, unit: '1', source: 'assumption: soft limits keep the piston in the middle half of the stroke, away from the end caps'}
  band_high: {value: 0.75, unit: '1', source: 'assumption: as band_low'}
  lookahead: {value: 0.03, unit: s, source: 'assumption: the edge is checked 30 ms ahead, about the time the opposite mode needs (4 ms valve delay plus braking) to stop a 1 m/s piston'}
  seed: {value: 0, unit: '1', source: 'assumption: seeded draws make the experiment repeatable'}
excite_push:
  pulse_on: {value: 0.005, unit: s, source: 'assumption: 1 ms longer than the 4 ms opening delay (thesis 3.6), so each pulse lets air flow for about 2 ms'}
  pulse_period: {value: 0.04, unit: s, source: 'assumption: the pressure difference rises by a few kPa per pulse, slowly against the piston breakaway'}
  push_distance: {value: 0.005, unit: m, source: 'assumption: 5 mm of sliding per push, then both chambers vent and the next push goes the other way'}
  rest: {value: 0.2, unit: s, source: 'assumption: both chambers vent for about a third of their time constant between pushes'}
  band_low: {value: 0.25, unit: '1', source: 'assumption: as excite_random'}
  band_high: {value: 0.75, unit: '1', source: 'assumption: as excite_random'}
excite_endstop:
  approach: {value: 2.0, unit: s, source: 'assumption: pulsed filling creeps the piston onto the end stop (the 0.3 m from mid-stroke of the HFC in under 2 s) instead of striking it'}
  pulse_on: {value: 0.008, unit: s, source: 'assumption: as excite_push'}
  pulse_period: {value: 0.02, unit: s, source: 'assumption: twice the rate of excite_push, to reach the end stop within the approach'}
  fill: {value: 0.6, unit: s, source: 'thesis 3.6: filling curves to near the supply pressure (the largest chamber takes about 1 s to reach it fully)'}
  vent: {value: 0.8, unit: s, source: 'thesis 3.6: venting curves (time constant about 0.5 s for the largest chamber)'}
  gap: {value: 0.001, unit: s, source: 'assumption: 1 ms off-gaps, shorter than the 2 ms closing delay, so the reopening time reveals the closing delay (3.6.7)'}
  gaps: {value: 10, unit: '1', source: 'assumption: ten short gaps per chamber'}
  gap_period: {value: 0.02, unit: s, source: 'assumption: a gap every 20 ms during the gap train'}
