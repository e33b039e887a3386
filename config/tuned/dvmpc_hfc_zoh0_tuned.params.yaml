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
      w_v: 6.454652390157607e-05
      w_du: 2.51443396340514e-05
      w_p: 2.2284823308369694e-17
      w_ps: 9.27862331443545e-15
