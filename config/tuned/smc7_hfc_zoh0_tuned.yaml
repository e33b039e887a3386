# SMC7 gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 7.290. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | published | 9.488 | 62.15 | 17.88 | 1.63 | 12 | 0 |
# | tuned | 7.201 | 65.32 | 3.94 | 0.47 | 0 | 0 |
controller: smc7
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml
gains:
  omega:
    value: 28.09094710115387
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml'
  zeta:
    value: 0.6965820774621799
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml'
  eps:
    value: 0.0011099007222719014
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml'
  beta:
    value: 0.002900007554199793
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh0.db --out config/tuned/smc7_hfc_zoh0_tuned.yaml'
