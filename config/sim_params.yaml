# ROS 2 params file of the simulated graph (launch/sim.launch.py; `--params-file` of ros2 run).
# The values are the headless runner's and the CLI's defaults (test/test_node_logic.py checks
# that this file loads into `RunConfig()`). SI units unless the name says otherwise.
# The controllers' gains default to config/controllers.yaml (and dvmpc.yaml); override one here
# as e.g.  controller: {ros__parameters: {smc3: {omega: 30.0}}}.
/**:
  ros__parameters:
    cylinder: hfc               # hfc | lfc | a cylinder file path (read-only)
    trajectory: multistep       # the trajectory node plays it; the plant starts at its start
    trajectory_params: ''       # YAML mapping, e.g. '{amplitude: 0.05}'; '' = the defaults
    safe_state: hold            # hold (all valves off) | vent (V2 and V4 open)

plant:
  ros__parameters:
    mass_kg: 0.0                # simulated moving mass; 0 = the cylinder file's (2.14 kg)
    seed: 0                     # sensor noise seed
    sensors: true               # encoder quantisation, pressure noise and 95 Hz filter
    lockstep: true              # the plant owns /clock and waits for each command
    command_timeout_ms: 1000    # lockstep: then the command is missed and the last one held
    expected_subscribers: 3     # trajectory, controller, metrics (+1 with a bag): wait for them
    start_delay_ms: 500         # settling time once the graph is connected

trajectory:
  ros__parameters:
    auto_start: true            # start with the first sample
    exit_on_end: false          # true: the node exits after the trajectory (ends a launch)

controller:
  ros__parameters:
    controller: smc3            # smc3 | smc7 | smci3 | smci7 | dvmpc, switchable at runtime
    zoh_ms: 0                   # zero-order hold, 0 = none
    model_mass_kg: 0.0          # model-based controllers' mass; 0 = the cylinder file's
    estimator: filtered         # filtered | ideal (simulation diagnosis, needs the truth topic)
    warmup_ms: 100              # history a newly selected controller observes (bumpless)

metrics:
  ros__parameters:
    settle_band_m: 0.001        # settling band of ts (thesis 5.2.3)
    report_every: 100           # running RMSE/SPS every 100 samples
