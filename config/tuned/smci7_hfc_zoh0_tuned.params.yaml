# ROS 2 params file: the controller node runs smci7 with the gains of a gains file
# (made for hfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smci7
    zoh_ms: 0
    smci7:
      omega: 1.5051975588737154
      zeta: 7.534672246195206
      eps: 0.003546145579702211
      beta: 0.045053367830541244
