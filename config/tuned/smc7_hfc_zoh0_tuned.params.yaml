# ROS 2 params file: the controller node runs smc7 with the gains of a gains file
# (made for hfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smc7
    zoh_ms: 0
    smc7:
      omega: 28.09094710115387
      zeta: 0.6965820774621799
      eps: 0.0011099007222719014
      beta: 0.002900007554199793
