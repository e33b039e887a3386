# ROS 2 params file: the controller node runs smc3 with the gains of a gains file
# (made for hfc, ZOH 5 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smc3
    zoh_ms: 5
    smc3:
      omega: 28.900078596134495
      zeta: 0.6971264937424732
      eps: 0.002387614447138897
