# ROS 2 params file: the controller node runs smci7 with the gains of a gains file
# (made for hfc, ZOH 5 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smci7
    zoh_ms: 5
    smci7:
      omega: 2.228505096429542
      zeta: 4.837219928118427
      eps: 0.005015111288924029
      beta: 0.04771323651802354
