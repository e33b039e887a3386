# Gains of the sliding-mode controllers (thesis 4.2, 4.3; published values in notes.md, thesis
# ch. 5). Every leaf is {value, unit, source}; SI units. The same gains serve HFC and LFC.
# Surfaces (notes.md erratum 10), e = y - y_d:
#   SMC3/SMC7:   s = e''/w^2 + 2 z e'/w + e                        [m]   -> eps, beta in m
#   SMCI3/SMCI7: s = e''/w^3 + 3 z e'/w^2 + 3 z^2 e/w + int(e) dt  [m s] -> eps, beta, e_limit in m s
# Validated by pneumatic_servo.control.smc.load_gains (ranges there; beta must exceed eps).

estimator:
  cutoff: {value: 50.0, unit: Hz, source: 'thesis 4.2 / notes.md published parameters: 50 Hz low-pass for the velocity and acceleration estimates (filter design is a gap: 2nd-order Butterworth, see control/estimator.py)'}

smc3:
  omega: {value: 40.0, unit: rad/s, source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 w = 40 rad/s'}
  zeta: {value: 0.6, unit: '1', source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 z = 0.6'}
  eps: {value: 0.0005, unit: m, source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 eps = 0.5 mm; s of (4.2.9) is in m'}

smc7:
  omega: {value: 40.0, unit: rad/s, source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 w = 40 rad/s'}
  zeta: {value: 0.6, unit: '1', source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 z = 0.6'}
  eps: {value: 0.0005, unit: m, source: 'notes.md published parameters (thesis ch. 5): SMC3/SMC7 eps = 0.5 mm; s of (4.2.16) is in m'}
  beta: {value: 0.002, unit: m, source: 'notes.md published parameters (thesis ch. 5): SMC7 beta = 2 mm'}
  tau: {value: 0.01, unit: s, source: 'notes.md published parameters (thesis ch. 5): SMC7 tau = 10 ms (minimum dwell between the two candidate modes of a region, erratum 9)'}

smci3:
  omega: {value: 5.0, unit: rad/s, source: 'notes.md published parameters (thesis ch. 5): SMCI3/SMCI7 w = 5 rad/s'}
  zeta: {value: 5.0, unit: '1', source: 'notes.md published parameters (thesis ch. 5): SMCI3/SMCI7 z = 5'}
  eps: {value: 0.005, unit: m s, source: 'notes.md published parameters (thesis ch. 5): SMCI eps = 5 mm, read as 5 mm s because s of (4.3.1) is in m s; at rest (int e = 0) it is a deadband |e| <= eps*w/(3 z^2) = 0.33 mm'}
  e_limit: {value: 0.01, unit: m s, source: 'assumption (gap in notes.md, thesis tunes it by hand): 10 mm s = 2*eps. Lower bound: e_limit > eps so that the bounded integral alone can drive s out of the deadband when the piston sticks with a small error (else integral action cannot remove a steady-state error); upper bound: a fully wound integral shifts the rest deadband of e by at most (e_limit + eps)/(3 z^2/w) = 1 mm, the settling band of thesis 5.2.3; and e_limit < beta - eps (SMCI7) so the integral alone never selects the large-force modes 6/7'}

smci7:
  omega: {value: 5.0, unit: rad/s, source: 'notes.md published parameters (thesis ch. 5): SMCI3/SMCI7 w = 5 rad/s'}
  zeta: {value: 5.0, unit: '1', source: 'notes.md published parameters (thesis ch. 5): SMCI3/SMCI7 z = 5'}
  eps: {value: 0.005, unit: m s, source: 'notes.md published parameters (thesis ch. 5): SMCI eps = 5 mm, read as 5 mm s because s of (4.3.1) is in m s; at rest (int e = 0) it is a deadband |e| <= eps*w/(3 z^2) = 0.33 mm'}
  beta: {value: 0.02, unit: m s, source: 'notes.md published parameters (thesis ch. 5): SMCI7 beta = 20 mm, read as 20 mm s (units of s in (4.3.1)); at rest a band |e| <= 1.33 mm'}
  tau: {value: 0.01, unit: s, source: 'notes.md published parameters (thesis ch. 5): SMCI7 tau = 10 ms (minimum dwell between the two candidate modes of a region, erratum 9)'}
  e_limit: {value: 0.01, unit: m s, source: 'assumption (gap in notes.md, thesis tunes it by hand): 10 mm s = 2*eps. Lower bound: e_limit > eps so that the bounded integral alone can drive s out of the deadband when the piston sticks with a small error (else integral action cannot remove a steady-state error); upper bound: a fully wound integral shifts the rest deadband of e by at most (e_limit + eps)/(3 z^2/w) = 1 mm, the settling band of thesis 5.2.3; and e_limit < beta - eps (SMCI7) so the integral alone never selects the large-force modes 6/7'}
