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
      w_v: 3.936857566913522e-08
      w_du: 0.00046865510321538926
      w_p: 1.8382494338759566e-19
      w_ps: 2.0370811025507776e-16
