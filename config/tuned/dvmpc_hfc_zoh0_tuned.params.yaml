# ROS 2 params file: the controller node runs dvmpc with the gains of a gains file
# (made for hfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: dvmpc
    zoh_ms: 0
    dvmpc:
      beam_decel: 5.0
      node_budget: 4500
      w_v: 5.758354454964594e-06
      w_du: 0.0019305403374735223
      w_p: 4.9558747088145134e-17
      w_ps: 6.760192897784461e-16
