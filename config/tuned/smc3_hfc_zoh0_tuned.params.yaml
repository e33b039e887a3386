# ROS 2 params file: the controller node runs smc3 with the gains of a gains file
# (made for hfc, ZOH 0 ms).
/**:
  ros__parameters:
    cylinder: hfc
controller:
  ros__parameters:
    controller: smc3
    zoh_ms: 0
    smc3:
      omega: 33.19315915349446
      zeta: 1.4895472455923897
      eps: 0.0019961860869641608
