# DVMPC (thesis 4.4): published weights per (cylinder, ZOH) and the choices the thesis left open.
# Every number is {value, unit, source}; SI units. Loaded and validated by
# pneumatic_servo.control.dvmpc.controller.load_settings; a missing (cylinder, hold) pair is an error.
common:
  d: {value: 1.0e-3, unit: s^2, source: 'assumption (gap in notes.md): V = e^2 + d*e_dot^2 weighs a velocity error like the position error it makes in sqrt(d) = 32 ms, about half the 75 ms HFC horizon; so the ellipse V < V_threshold is 0.5 mm by 16 mm/s'}
  v_threshold: {value: 2.5e-7, unit: m^2, source: 'assumption (gap in notes.md): (0.5 mm)^2, the SMC3/SMC7 deadband eps = 0.5 mm; inside it (4.4.7) only asks V to stay small, so the piston may rest within 0.5 mm without being forced to move'}
  pressure_switch: {value: 2.0e-3, unit: m, source: 'notes.md: w_ps replaces w_p when |e| < 2 mm; |e| is the measured error of the current sample (one weight per solve, like the thesis cost)'}
  velocity_window: {value: 0.005, unit: s, source: 'assumption: thesis 4.4.2 step 3 backward difference (y_k - y_{k-n})/(n*Ts) over 5 samples: the 0.01 mm encoder gives 2 mm/s steps (10 mm/s over 1 sample) for 2.5 ms lag, less than the 5 ms of the SMC low-pass'}
  beam_width: {value: 16, unit: '1', source: 'assumption: beam nodes kept per level of the compiled search; on 40 closed-loop states per case (benchmarks/dvmpc.py) 16 with per_first_mode 2 and the suffix-move local search is at or below NOMAD in every HFC hold 5 and LFC hold 5 state, where 64 (the first choice) cost 2-3x the time for a 2 % lower mean gap to the best-known plan'}
  per_first_mode: {value: 2, unit: '1', source: 'assumption: beam children kept besides per first-step mode (the decision applied now), so that a first move whose payoff shows late in the horizon is not pruned early'}
  node_budget: {value: 6000, unit: '1', source: 'assumption: prediction steps evaluated per solve at most, all phases (a block child of length L counts L); the beam takes about 3500 at N_p 15 and 4800 at N_p 20, the local search and the bound get the rest; at the 150-190 ns per step measured on this machine in session 4 (CPU time of back-to-back solves at load 3-4; the code before the step-length, knee, nogil and beam_decel commits costs the same, docs/benchmarks.md) it bounds a solve near 1 ms, the 1 ms period; past it the plan is completed by holding and flagged budget_hit'}
  refine_budget: {value: 2000, unit: '1', source: 'assumption: steps per solve at most for each of the local search and the branch and bound (within node_budget); one steepest-descent pass at N_p 15 costs about 1700; the bound proves optimality where it is tight (half of the N_p 5 benchmark states)'}
  beam_decel: {value: 0.0, unit: m/s^2, source: 'assumption: 0 = off, the beam ranks children by partial cost plus the next position term (how the published 5 ms figures were made). > 0: it adds the ITAE of where each child would rest if braked at this deceleration (search.py _rank), so that the plans of a stuck piston that move, whose payoff shows late, are not pruned. 5 m/s^2 is about what brakes a piston just after its breakaway (the HFC excess of static over kinetic friction, about 16 N, on 2.14 kg is 7 m/s^2, and a reversal takes the 4 ms valve delay); at the HFC 1 ms rest state of docs/results.md (3.58 mm off, 0.95 kg) 1, 2 and 5 m/s^2 return plans of J = 8.3e-3 to 8.5e-3 that reach the target, 0 and 20 the waiting plan of J = 1.98e-2. Off here: the published figures were made without it; measured in closed loop since (docs/results.md), the tuned 1 ms files of config/tuned/ set it to 5'}
  time_budget: {value: 0.0, unit: s, source: 'assumption: 0 = off, in simulation, so that runs are deterministic; set it (e.g. 0.8 of the control period) on a rig'}
  nomad_max_bb_eval: {value: 200, unit: '1', source: 'assumption: NOMAD blackbox evaluations per solve for the baseline solver'}
  substeps: {value: 1, unit: '1', source: 'thesis 4.4.2: one Verlet/Euler step per prediction step (the search''s next-step bound needs it); against the plant over 75 ms of random HFC mode sequences (30 states, equal mass) the position error was 0.34 mm mean / 5.1 mm max, 0.15 / 2.3 mm with 5 substeps'}
  valve_delays: true
  local_search: true
  # solve_ahead: at the sample where a hold's command is applied, solve the next hold's problem
  # from the state the model predicts at its start (under that command), and apply the result
  # at that hold's first sample: a real-time loop then gives the solve a whole hold (a worker
  # thread, rt.server) instead of the sample's budget. Off: the thesis' solve from the measured
  # state at each instant (what the published weights were tuned with).
  solve_ahead: false
  solver: search
# Published weights (thesis ch. 5 via notes.md), per cylinder and ZOH in ms. hold 1 is ours (both cylinders).
# The prediction schedule of an entry: `fine_steps` steps of one control period (the hold; 1 ms
# without one), then steps of `coarse_step` up to n_p steps; absent, every step is one period
# (the thesis). coarse_step must be a whole multiple of the period, at most 20 ms (the longest
# prediction step the thesis published, LFC ZOH 20 ms: explicit Euler of the pressures over a
# longer step overshoots), and the horizon at most 0.25 s (twice the longest published, LFC
# 6 x 20 ms: the model's open-loop error grows with it; benchmarks/dvmpc.py prints it). Every
# stage cost is weighted by its step's length in periods, so that the sums of (4.4.1) stay the
# thesis' integrals; switches are counted per step (4.4.2); (4.4.7) is at the horizon's end.
weights:
  hfc:
    '5':
      n_p: {value: 15, unit: '1', source: 'notes.md published DVMPC table, HFC ZOH 5 ms'}
      w_v: {value: 2.0e-6, unit: s^3/m, source: 'notes.md published DVMPC table, HFC ZOH 5 ms'}
      w_du: {value: 5.63e-5, unit: s m, source: 'notes.md published DVMPC table, HFC ZOH 5 ms'}
      w_p: {value: 3.0e-17, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, HFC ZOH 5 ms'}
      w_ps: {value: 1.5e-16, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, HFC ZOH 5 ms'}
    '10':
      n_p: {value: 10, unit: '1', source: 'notes.md published DVMPC table, HFC ZOH 10 ms'}
      w_v: {value: 2.0e-7, unit: s^3/m, source: 'notes.md published DVMPC table, HFC ZOH 10 ms'}
      w_du: {value: 5.43e-5, unit: s m, source: 'notes.md published DVMPC table, HFC ZOH 10 ms'}
      w_p: {value: 3.0e-18, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, HFC ZOH 10 ms'}
      w_ps: {value: 1.5e-17, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, HFC ZOH 10 ms'}
    '1':
      n_p: {value: 20, unit: '1', source: 'assumption (not published): 1 kHz DVMPC; 20 prediction steps (fine_steps, coarse_step) see 100 ms ahead at the search cost of the published LFC N_p 20. First 5 x 1 ms + 14 x 5 ms (75 ms, as far as the published 15 x 5 ms): on the nominal multistep it stayed at rest 10 mm from the last setpoint (SSE 2.67 mm): every plan that satisfies (4.4.7) within 75 ms breaks away at the horizon''s end, so the receding horizon kept waiting; with 100 ms a plan can push and brake (SSE 0.53 mm)'}
      fine_steps: {value: 4, unit: '1', source: 'assumption: the first 4 ms in 1 ms steps, so that the decision applied now (1 ms) and the 4 ms valve opening it starts are predicted at the sample rate'}
      coarse_step: {value: 0.006, unit: s, source: 'assumption: then 16 steps of 6 ms, to reach 100 ms in 20 steps (5 ms steps would need 24, past the node budget)'}
      w_v: {value: 2.0e-6, unit: s^3/m, source: 'assumption: HFC ZOH 5 ms value; with the step-length weighting every sum is its integral / 1 ms, so w_v, w_p keep their balance with the ITAE (tuning: see README, DVMPC at 1 ms)'}
      w_du: {value: 2.815e-4, unit: s m, source: 'assumption: HFC ZOH 5 ms value x 5: the other sums are 5 times the 5 ms ones (integral / 1 ms instead of / 5 ms), the switch count is not'}
      w_p: {value: 3.0e-17, unit: s^5 m^3 kg^-2, source: 'assumption: HFC ZOH 5 ms value'}
      w_ps: {value: 1.5e-16, unit: s^5 m^3 kg^-2, source: 'assumption: HFC ZOH 5 ms value'}
      blocks: [1, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
  lfc:
    '1':
      n_p: {value: 20, unit: '1', source: 'assumption (not published): 1 kHz DVMPC; 20 prediction steps (fine_steps, coarse_step), the search cost of the published N_p 20, see 132 ms ahead'}
      fine_steps: {value: 4, unit: '1', source: 'assumption: the first 4 ms in 1 ms steps (the decision applied now and the valve opening it starts), as on the HFC'}
      coarse_step: {value: 0.008, unit: s, source: 'assumption: then 16 steps of 8 ms (132 ms). With 6 ms (100 ms, the published 20 x 5 ms horizon) the LFC stayed at rest 5 mm from its last (5 mm) setpoint at 0.95 and 2.14 kg (SSE 1.50, 1.28 mm), the 75 ms HFC weakness (README, DVMPC at 1 ms); with 8 ms SSE 0.02-0.03 mm at the three payloads'}
      w_v: {value: 2.0e-9, unit: s^3/m, source: 'assumption: LFC ZOH 5 ms value (as on the HFC)'}
      w_du: {value: 2.8e-4, unit: s m, source: 'chosen by hand on a tuning scenario (nominal plant, 2.14 kg, seed 0; held-out in README): the reasoned start 7e-5 (the LFC ZOH 5 ms value x 5, as on the HFC) overshot the 100 mm steps by 6-13 mm at 11.8-22 switches/s; x4 (about the HFC 1 ms value) braked in time (OS 0.06 mm, SPS 5.2 at 2.14 kg)'}
      w_p: {value: 3.0e-17, unit: s^5 m^3 kg^-2, source: 'assumption: LFC ZOH 5 ms value'}
      w_ps: {value: 1.5e-16, unit: s^5 m^3 kg^-2, source: 'assumption: LFC ZOH 5 ms value'}
      blocks: [1, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
    '5':
      n_p: {value: 20, unit: '1', source: 'notes.md published DVMPC table, LFC ZOH 5 ms'}
      w_v: {value: 2.0e-9, unit: s^3/m, source: 'notes.md published DVMPC table, LFC ZOH 5 ms'}
      w_du: {value: 1.4e-5, unit: s m, source: 'notes.md published DVMPC table, LFC ZOH 5 ms'}
      w_p: {value: 3.0e-17, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 5 ms'}
      w_ps: {value: 1.5e-16, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 5 ms'}
    '10':
      n_p: {value: 10, unit: '1', source: 'notes.md published DVMPC table, LFC ZOH 10 ms'}
      w_v: {value: 2.0e-8, unit: s^3/m, source: 'notes.md published DVMPC table, LFC ZOH 10 ms'}
      w_du: {value: 9.0e-6, unit: s m, source: 'notes.md published DVMPC table, LFC ZOH 10 ms'}
      w_p: {value: 9.0e-18, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 10 ms'}
      w_ps: {value: 9.0e-17, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 10 ms'}
    '20':
      n_p: {value: 6, unit: '1', source: 'notes.md published DVMPC table, LFC ZOH 20 ms'}
      w_v: {value: 2.0e-8, unit: s^3/m, source: 'notes.md published DVMPC table, LFC ZOH 20 ms'}
      w_du: {value: 3.0e-6, unit: s m, source: 'notes.md published DVMPC table, LFC ZOH 20 ms'}
      w_p: {value: 0.0, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 20 ms'}
      w_ps: {value: 1.5e-17, unit: s^5 m^3 kg^-2, source: 'notes.md published DVMPC table, LFC ZOH 20 ms'}
