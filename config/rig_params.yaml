# ROS 2 params file of the rig's graph (launch/rig.launch.py): the daq node instead of the plant.
# The cylinder must be the rig config's (rig.launch.py passes it from the rig config). SI units
# unless the name says otherwise. Gains default to config/controllers.yaml and dvmpc.yaml.
/**:
  ros__parameters:
    cylinder: hfc               # the cylinder of config/rig_sim.yaml and rig_ni_pcie6365.yaml
    trajectory: multistep
    trajectory_params: ''
    safe_state: hold            # the controller's last answer on shutdown (the daq node uses
                                # the rig config's safety.safe_state)

daq:
  ros__parameters:
    rig: rig_sim                # rig_ni_pcie6365 on the real rig
    backend: ''                 # '' = the rig config's (sim | nidaqmx)
    status_period_ms: 1000

trajectory:
  ros__parameters:
    auto_start: true
    exit_on_end: false

controller:
  ros__parameters:
    controller: smc3
    zoh_ms: 0
    model_mass_kg: 0.0          # 0 = the cylinder file's mass
    estimator: filtered         # a rig has no truth: only filtered
    warmup_ms: 100
    dvmpc:
      solve_ahead: true         # a rig must answer every sample in its period: DVMPC's solve
                                # (about the 1 ms period's length here) runs beside the loop,
                                # a hold ahead, not inside a sample (off in config/dvmpc.yaml:
                                # the thesis' solve at the sample, of the offline comparison;
                                # docs/interface.md has the figures of both). distributed:=true
                                # has no solve thread: the controller node solves ahead in its
                                # callback, no sooner; set it false there

metrics:
  ros__parameters:
    settle_band_m: 0.001
    report_every: 100
