# DVMPC at the 1 kHz sample rate against the published 5 ms hold, on the plants of the Monte
# Carlo study (config/studies/monte_carlo.yaml: the same 50 perturbed plants, same seed and
# ranges), on both cylinders, 200 runs:
#   pneumatic-servo study config/studies/dvmpc_1ms.yaml --table dvmpc_1ms.csv
# The 1 ms DVMPC runs the tuned gains of config/tuned/ (their headers say how they were made);
# the 5 ms one the published weights. The report's SSE p50 and p90 per grid are the Monte Carlo
# figures of docs/results.md ("The tuned 1 ms DVMPC").
name: dvmpc_1ms
grids:
  - name: hfc dvmpc zoh 5 ms published
    cylinders: hfc
    controllers: dvmpc
    zoh_ms: 5
    monte_carlo: &plants
      samples: 50
      seed: 2026
      friction: {distribution: uniform, low: 0.8, high: 1.2}
      dead_volumes: {distribution: uniform, low: 0.5, high: 2.0}
      valve_delays: {distribution: uniform, low: 0.75, high: 1.25}
      flow_coefficients: {distribution: normal, mean: 1.0, std: 0.05}
      supply_pressure: {distribution: uniform, low: 0.95, high: 1.05}
  - name: hfc dvmpc 1 ms tuned
    cylinders: hfc
    controllers: dvmpc
    zoh_ms: 0
    gains: [../tuned/dvmpc_hfc_zoh0_tuned.yaml]
    monte_carlo: *plants
  - name: lfc dvmpc zoh 5 ms published
    cylinders: lfc
    controllers: dvmpc
    zoh_ms: 5
    monte_carlo: *plants
  - name: lfc dvmpc 1 ms tuned
    cylinders: lfc
    controllers: dvmpc
    zoh_ms: 0
    gains: [../tuned/dvmpc_lfc_zoh0_tuned.yaml]
    monte_carlo: *plants
