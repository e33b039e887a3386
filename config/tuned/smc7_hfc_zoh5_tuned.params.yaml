# ROS 2 params file: the controller node runs smc7 with the gains of a gains file
# (made for hfc, ZOH 5 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smc7
    zoh_ms: 5
    smc7:
      omega: 29.107471000092158
      zeta: 0.6569383302526489
      eps: 0.001425532401081444
      beta: 0.0018358841491446952
