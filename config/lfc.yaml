# Low friction cylinder (LFC): SMC CM2XB25-300 single rod, same valves and sensors as the HFC.
# Every number is {value, unit, source}; SI units, pressures absolute, positions in the thesis
# frame (Va = Aa*y, Vb = Ab*(L - y), y in [y_a0, y_b0]). Loaded by pneumatic_servo.model.params.
name: lfc
description: SMC CM2XB25-300 single-rod low friction cylinder (thesis ch. 5)
gas:
  R: {value: 287.0, unit: J/(kg K), source: 'notes.md gaps: R = 287 J/(kg K) for air'}
  K: {value: 1.4, unit: '1', source: 'thesis 3.4: K = 1.4 for air'}
  T: {value: 293.15, unit: K, source: 'assumption: 20 C laboratory air; isothermal-T model of 3.4 (notes.md gaps)'}
  p0: {value: 101325.0, unit: Pa, source: 'notes.md gaps: P0 = 101.325 kPa (standard atmosphere)'}
cylinder:
  area_a: {value: 4.908738521234052e-04, unit: m^2, source: 'notes.md LFC: 25 mm bore, Aa = pi/4*(0.025 m)^2 (cap side, no rod)'}
  area_b: {value: 4.123340357836604e-04, unit: m^2, source: 'notes.md LFC: 10 mm rod on the chamber B side, Ab = pi/4*(0.025^2 - 0.010^2) m^2 (design.md)'}
  stroke: {value: 0.3, unit: m, source: 'notes.md LFC: 300 mm stroke'}
  dead_volume_a: {value: 1.0e-05, unit: m^3, source: 'assumption: same valves, tubing and flow controls as the HFC, similar 25 mm end-cover cavity; ~1e-5 m^3 gives y_a0 = 20.4 mm (gap in notes.md)'}
  dead_volume_b: {value: 1.0e-05, unit: m^3, source: 'assumption: same plumbing as chamber A; rod-side cavity taken equal (gap in notes.md)'}
  mass: {value: 2.14, unit: kg, source: 'notes.md LFC: nominal mass 2.14 kg'}
supply:
  ps: {value: 600000.0, unit: Pa, source: 'thesis 3.3/5.2.1: 0.6 MPa, read as ABSOLUTE (assumption: the P51 sensors span 0-100 psia = 0-0.69 MPa abs, 0.6 MPa gauge would exceed it; design.md)'}
valves:
  a:
    c_fill: {value: 3.74e-06, unit: sqrt(m kg), source: 'notes.md LFC: same valves; Table 3.6.1 valve A'}
    c_dis: {value: 4.65e-09, unit: m s, source: 'notes.md LFC: same valves; Table 3.6.1 valve A; outflow c_dis*(P - P0) (notes.md erratum 3)'}
    c_choked_fill: {value: 1.97e-08, unit: m s, source: 'notes.md LFC: same valves; Table 3.6.1 valve A'}
    zeta_choked: {value: 0.29, unit: '1', source: 'thesis 3.6: zeta_choked = 0.29 for charging'}
    tau_open: {value: 0.004, unit: s, source: 'thesis 3.6: MAC switch-on delay about 4 ms (erratum 5: state += Ts/tau_open)'}
    tau_close: {value: 0.002, unit: s, source: 'thesis 3.6: MAC switch-off delay about 2 ms (erratum 5: state -= Ts/tau_close)'}
  b:
    c_fill: {value: 4.33e-06, unit: sqrt(m kg), source: 'notes.md LFC: same valves; Table 3.6.1 valve B'}
    c_dis: {value: 4.89e-09, unit: m s, source: 'notes.md LFC: same valves; Table 3.6.1 valve B; outflow c_dis*(P - P0) (notes.md erratum 3)'}
    c_choked_fill: {value: 2.30e-08, unit: m s, source: 'notes.md LFC: same valves; Table 3.6.1 valve B'}
    zeta_choked: {value: 0.29, unit: '1', source: 'thesis 3.6: zeta_choked = 0.29 for charging'}
    tau_open: {value: 0.004, unit: s, source: 'thesis 3.6: MAC switch-on delay about 4 ms'}
    tau_close: {value: 0.002, unit: s, source: 'thesis 3.6: MAC switch-off delay about 2 ms'}
friction:
  model: classical
  fs: {value: 18.0, unit: N, source: 'notes.md LFC: classical friction (3.5.2) Fs = 18 N'}
  fc: {value: 13.0, unit: N, source: 'notes.md LFC: Fc = 13 N'}
  cv: {value: 44.0, unit: N s/m, source: 'notes.md LFC: Cv = 44 N s/m'}
  vs: {value: 0.0189, unit: m/s, source: 'assumption: Stribeck velocity not published for the LFC; the HFC value of Table 3.5.2 (design.md)'}
sensors:
  enabled: true
  encoder_resolution: {value: 1.0e-05, unit: m, source: 'thesis 3.3: linear encoder resolution 0.01 mm'}
  pressure_noise_std: {value: 690.0, unit: Pa, source: 'assumption: 0.1 % of the P51-100-A span (100 psia = 689.5 kPa) as white noise per 1 kHz sample before the RC filter; the datasheet accuracy (about +-0.5 % FS, mostly static offset/linearity) is not sample-to-sample noise, and a 16-bit PCIe-6365 reading adds only ~30 Pa'}
  pressure_filter_hz: {value: 95.0, unit: Hz, source: 'thesis 3.2: RC filters with a 95 Hz cut-off on the pressure sensors'}
simulation:
  dt: {value: 0.001, unit: s, source: 'thesis 3.3/5.2.1: 1 kHz sampling'}
  substeps: {value: 1, unit: '1', source: 'assumption: exact pressure updates and Verlet at 1 ms are accurate for the stiffest case (pneumatic spring at a dead volume, omega*dt < 0.2); raise for convergence studies'}
