# ROS 2 params file: the controller node runs smci3 with the gains of a gains file
# (made for hfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smci3
    zoh_ms: 0
    smci3:
      omega: 2.3481046551822398
      zeta: 5.347020791508176
      eps: 0.014759000234969242
