# Every simulation setting of the thesis's chapter 5 (5.2), one run each (70 runs, seed 0):
#   pneumatic-servo study config/studies/chapter5.yaml --table chapter5.csv
# Holds in ms, masses in kg (the CLI's units). The controllers' model keeps the nominal
# 2.14 kg, so the 0.95 and 3.24 kg payloads are the payload-mismatch cases. DVMPC without a
# hold runs our own (unpublished, untuned) 1 ms weights of config/dvmpc.yaml; the LFC has no
# 1 ms weights, so it runs the holds the thesis ran it with.
name: chapter5
grids:
  - name: hfc nominal
    cylinders: hfc
    controllers: [smc3, smc7, smci3, smci7, dvmpc]
    zoh_ms: [0, 5, 10]
  - name: hfc payload mismatch
    cylinders: hfc
    controllers: [smc3, smc7, smci3, smci7, dvmpc]
    zoh_ms: 5
    mass_kg: [0.95, 3.24]
  - name: lfc
    cylinders: lfc
    controllers: [smc3, smc7, smci3, smci7, dvmpc]
    zoh_ms: [5, 10, 20]
    mass_kg: [2.14, 0.95, 3.24]
