# High friction cylinder (HFC): Festo DGPL-25-600 rodless, four MAC 34B on/off valves.
# Every number is {value, unit, source}; SI units, pressures absolute, positions in the thesis
# frame (Va = Aa*y, Vb = Ab*(L - y), y in [y_a0, y_b0]). Loaded by pneumatic_servo.model.params.
name: hfc
description: Festo DGPL-25-600 rodless high friction cylinder (thesis ch. 3)
gas:
  R: {value: 287.0, unit: J/(kg K), source: 'notes.md gaps: R = 287 J/(kg K) for air'}
  K: {value: 1.4, unit: '1', source: 'thesis 3.4: K = 1.4 for air'}
  T: {value: 293.15, unit: K, source: 'assumption: 20 C laboratory air; isothermal-T model of 3.4 (notes.md gaps)'}
  p0: {value: 101325.0, unit: Pa, source: 'notes.md gaps: P0 = 101.325 kPa (standard atmosphere)'}
cylinder:
  area_a: {value: 4.908738521234052e-04, unit: m^2, source: 'thesis 3.3: 25 mm bore, Aa = pi/4*(0.025 m)^2'}
  area_b: {value: 4.908738521234052e-04, unit: m^2, source: 'thesis 3.4: rodless, Aa = Ab'}
  stroke: {value: 0.6, unit: m, source: 'thesis 3.3: 600 mm stroke'}
  dead_volume_a: {value: 1.0e-05, unit: m^3, source: 'assumption: end-cap/port cavity ~3 cm^3 + ~0.5 m of 4 mm ID tubing ~6 cm^3 + valve and AS2200 flow-control passages ~1 cm^3; gives y_a0 = 20.4 mm (gap in notes.md)'}
  dead_volume_b: {value: 1.0e-05, unit: m^3, source: 'assumption: same plumbing as chamber A (symmetric rig); gap in notes.md'}
  mass: {value: 2.14, unit: kg, source: 'thesis 5.2.1: nominal moving mass 2.14 kg'}
supply:
  ps: {value: 600000.0, unit: Pa, source: 'thesis 3.3/5.2.1: 0.6 MPa, read as ABSOLUTE (assumption: the P51 sensors span 0-100 psia = 0-0.69 MPa abs, 0.6 MPa gauge would exceed it; design.md)'}
valves:
  a:
    c_fill: {value: 3.74e-06, unit: sqrt(m kg), source: 'Table 3.6.1 valve A'}
    c_dis: {value: 4.65e-09, unit: m s, source: 'Table 3.6.1 valve A; outflow c_dis*(P - P0) (notes.md erratum 3)'}
    c_choked_fill: {value: 1.97e-08, unit: m s, source: 'Table 3.6.1 valve A'}
    zeta_choked: {value: 0.29, unit: '1', source: 'thesis 3.6: zeta_choked = 0.29 for charging'}
    tau_open: {value: 0.004, unit: s, source: 'thesis 3.6: MAC switch-on delay about 4 ms (erratum 5: state += Ts/tau_open)'}
    tau_close: {value: 0.002, unit: s, source: 'thesis 3.6: MAC switch-off delay about 2 ms (erratum 5: state -= Ts/tau_close)'}
  b:
    c_fill: {value: 4.33e-06, unit: sqrt(m kg), source: 'Table 3.6.1 valve B'}
    c_dis: {value: 4.89e-09, unit: m s, source: 'Table 3.6.1 valve B; outflow c_dis*(P - P0) (notes.md erratum 3)'}
    c_choked_fill: {value: 2.30e-08, unit: m s, source: 'Table 3.6.1 valve B'}
    zeta_choked: {value: 0.29, unit: '1', source: 'thesis 3.6: zeta_choked = 0.29 for charging'}
    tau_open: {value: 0.004, unit: s, source: 'thesis 3.6: MAC switch-on delay about 4 ms'}
    tau_close: {value: 0.002, unit: s, source: 'thesis 3.6: MAC switch-off delay about 2 ms'}
friction:
  model: hfc
  fs0_p: {value: 56.7, unit: N, source: 'Table 3.5.2 positive F_s0 (Table 3.5.1 average)'}
  fs0_n: {value: 56.9, unit: N, source: 'Table 3.5.2 negative F_s0; F_s,n = -56.9 + alpha_n*dP (erratum 1)'}
  alpha_p: {value: 6.66e-05, unit: N/Pa, source: 'Table 3.5.2 positive alpha_p'}
  alpha_n: {value: 1.01e-04, unit: N/Pa, source: 'Table 3.5.2 negative alpha_p'}
  fc0_p: {value: 26.3, unit: N, source: 'Table 3.5.2 positive F_c0'}
  fc0_n: {value: 24.4, unit: N, source: 'Table 3.5.2 negative F_c0; F_c,n = -24.4 + beta_n*dP (erratum 1)'}
  beta_p: {value: 1.99e-04, unit: N/Pa, source: 'Table 3.5.2 positive beta'}
  beta_n: {value: 2.28e-04, unit: N/Pa, source: 'Table 3.5.2 negative beta'}
  cv_p: {value: 35.40, unit: N s/m, source: 'Table 3.5.2 positive C_v'}
  cv_n: {value: 42.01, unit: N s/m, source: 'Table 3.5.2 negative C_v'}
  vs_p: {value: 0.0189, unit: m/s, source: 'Table 3.5.2 positive v_s'}
  vs_n: {value: 0.0189, unit: m/s, source: 'Table 3.5.2 negative v_s'}
sensors:
  enabled: true
  encoder_resolution: {value: 1.0e-05, unit: m, source: 'thesis 3.3: linear encoder resolution 0.01 mm'}
  pressure_noise_std: {value: 690.0, unit: Pa, source: 'assumption: 0.1 % of the P51-100-A span (100 psia = 689.5 kPa) as white noise per 1 kHz sample before the RC filter; the datasheet accuracy (about +-0.5 % FS, mostly static offset/linearity) is not sample-to-sample noise, and a 16-bit PCIe-6365 reading adds only ~30 Pa'}
  pressure_filter_hz: {value: 95.0, unit: Hz, source: 'thesis 3.2: RC filters with a 95 Hz cut-off on the pressure sensors'}
simulation:
  dt: {value: 0.001, unit: s, source: 'thesis 3.3/5.2.1: 1 kHz sampling'}
  substeps: {value: 1, unit: '1', source: 'assumption: exact pressure updates and Verlet at 1 ms are accurate for the stiffest case (pneumatic spring at a dead volume, omega*dt < 0.2); raise for convergence studies'}
