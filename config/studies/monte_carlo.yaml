# A robustness study: every controller on the HFC at a 5 ms hold (the published gains) over 50
# perturbed plants, the same 50 for each controller (seeded), 250 runs:
#   pneumatic-servo study config/studies/monte_carlo.yaml --table monte_carlo.csv
# Each factor scales its group of the published parameters (see README, Studies); the ranges
# are our assumptions of a rig's spread, not measured.
name: monte_carlo
grids:
  - name: hfc zoh 5 ms
    cylinders: hfc
    controllers: [smc3, smc7, smci3, smci7, dvmpc]
    zoh_ms: 5
    monte_carlo:
      samples: 50
      seed: 2026
      friction: {distribution: uniform, low: 0.8, high: 1.2}
      dead_volumes: {distribution: uniform, low: 0.5, high: 2.0}
      valve_delays: {distribution: uniform, low: 0.75, high: 1.25}
      flow_coefficients: {distribution: normal, mean: 1.0, std: 0.05}
      supply_pressure: {distribution: uniform, low: 0.95, high: 1.05}
