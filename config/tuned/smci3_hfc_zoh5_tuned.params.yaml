# ROS 2 params file: the controller node runs smci3 with the gains of a gains file
# (made for hfc, ZOH 5 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smci3
    zoh_ms: 5
    smci3:
      omega: 4.096248809024199
      zeta: 3.6644608851075864
      eps: 0.01940531841767383
