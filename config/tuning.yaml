# `pneumatic-servo tune`: the objective, the scenario sets and the gains' search ranges.
# Objective of one run (lower is better), in the CLI's edge units:
#   cost = rmse * RMSE[mm] + sse * SSE[mm] + sps * SPS[1/s] + ts_na * (steps that never settle)
# and `penalty` instead for a failed run or one whose RMSE, SSE or SPS is N/A (unstable).
# A trial's objective is the mean cost over the tuning scenarios.
objective:
  rmse: {value: 0.1, unit: 1/mm, source: 'assumption: RMSE is dominated by the step transients (55-70 mm on the HFC multistep); 5 mm of RMSE weigh like 0.5 mm of SSE'}
  sse: {value: 1.0, unit: 1/mm, source: 'assumption: the steady-state error is what a positioning user tunes for (thesis 5.2.3 SSE)'}
  sps: {value: 0.05, unit: s, source: 'assumption: valve wear; 10 switches/s per valve weigh like 0.5 mm of SSE'}
  ts_na: {value: 0.25, unit: '1', source: 'assumption: a step that never stays within 1 mm (ts N/A) costs like 0.25 mm of SSE'}
  penalty: {value: 100.0, unit: '1', source: 'assumption: a failed or unstable run costs more than any run that tracks (a typical cost is 5-15)'}
# Scenario sets: payload masses x seeds x plants (the published plant and `mc_samples`
# perturbed plants drawn with `mc_seed` from `perturbations`). The held-out set shares no
# payload, seed or perturbed plant with the tuning set.
scenarios:
  tuning: {mass_kg: [0.95, 2.14, 3.24], seeds: [0], mc_samples: 1, mc_seed: 1}
  held_out: {mass_kg: [1.5, 2.8], seeds: [7], mc_samples: 1, mc_seed: 2}
perturbations:
  friction: {distribution: uniform, low: 0.85, high: 1.15}
  dead_volumes: {distribution: uniform, low: 0.7, high: 1.3}
  valve_delays: {distribution: uniform, low: 0.8, high: 1.2}
  flow_coefficients: {distribution: uniform, low: 0.9, high: 1.1}
  supply_pressure: {distribution: uniform, low: 0.95, high: 1.05}
# Search ranges: {low, high, unit, scale: log | linear, source}; each bound must be accepted by
# the controller's own loader (checked when tuning starts).
space:
  smc3:
    omega: {low: 10.0, high: 160.0, unit: rad/s, scale: log, source: 'assumption: x1/4 to x4 around the published 40 rad/s'}
    zeta: {low: 0.3, high: 2.0, unit: '1', scale: linear, source: 'assumption: around the published 0.6, up to strongly overdamped'}
    eps: {low: 1.0e-4, high: 3.0e-3, unit: m, scale: log, source: 'assumption: x1/5 to x6 around the published 0.5 mm'}
  smc7:
    omega: {low: 10.0, high: 160.0, unit: rad/s, scale: log, source: 'assumption: as smc3'}
    zeta: {low: 0.3, high: 2.0, unit: '1', scale: linear, source: 'assumption: as smc3'}
    eps: {low: 1.0e-4, high: 1.5e-3, unit: m, scale: log, source: 'assumption: as smc3, below the smallest beta'}
    beta: {low: 1.6e-3, high: 8.0e-3, unit: m, scale: log, source: 'assumption: x0.8 to x4 around the published 2 mm, above the largest eps'}
  smci3:
    omega: {low: 1.0, high: 40.0, unit: rad/s, scale: log, source: 'assumption: x1/5 to x8 around the published 5 rad/s'}
    zeta: {low: 1.0, high: 10.0, unit: '1', scale: log, source: 'assumption: around the published 5'}
    eps: {low: 5.0e-4, high: 2.0e-2, unit: m s, scale: log, source: 'assumption: x1/10 to x4 around the published 5 mm s'}
  smci7:
    omega: {low: 1.0, high: 40.0, unit: rad/s, scale: log, source: 'assumption: as smci3'}
    zeta: {low: 1.0, high: 10.0, unit: '1', scale: log, source: 'assumption: as smci3'}
    eps: {low: 5.0e-4, high: 8.0e-3, unit: m s, scale: log, source: 'assumption: as smci3, below the smallest beta'}
    beta: {low: 1.0e-2, high: 6.0e-2, unit: m s, scale: log, source: 'assumption: x0.5 to x3 around the published 20 mm s, above the largest eps and e_limit + eps'}
  dvmpc:
    w_v: {low: 1.0e-8, high: 1.0e-4, unit: s^3/m, scale: log, source: 'assumption: the published tables span 2e-9 to 2e-6; two decades either side of the HFC 5 ms value'}
    w_du: {low: 1.0e-6, high: 1.0e-2, unit: s m, scale: log, source: 'assumption: the published 3e-6 to 5.6e-5 and our 1 ms guess 2.8e-4, widened'}
    w_p: {low: 1.0e-19, high: 1.0e-15, unit: s^5 m^3 kg^-2, scale: log, source: 'assumption: two decades around the published 3e-17'}
    w_ps: {low: 1.0e-18, high: 1.0e-14, unit: s^5 m^3 kg^-2, scale: log, source: 'assumption: two decades around the published 1.5e-16'}
