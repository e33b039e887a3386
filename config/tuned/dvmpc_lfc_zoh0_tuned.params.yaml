# ROS 2 params file: the controller node runs dvmpc with the gains of a gains file
# (made for lfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: lfc
controller:
  ros__parameters:
    controller: dvmpc
    zoh_ms: 0
    dvmpc:
      beam_decel: 5.0
      node_budget: 4500
      w_v: 8.212461922256872e-05
      w_du: 0.0015726578854179517
      w_p: 7.013219779945802e-18
      w_ps: 1.3246974647468384e-15
