# SMC7 gains tuned for the HFC, ZOH 5 ms (multistep), by:
#   pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml
# 80 trials (tpe); best tuning objective 7.754. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 10.658 | 62.82 | 14.38 | 2.72 | 15 | 0 |
# | tuned | 7.706 | 65.67 | 5.81 | 0.66 | 3 | 0 |
controller: smc7
tuned_for:
  cylinder: hfc
  zoh_ms: 5
command: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml
gains:
  omega:
    value: 29.107471000092158
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml'
  zeta:
    value: 0.6569383302526489
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml'
  eps:
    value: 0.001425532401081444
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml'
  beta:
    value: 0.0018358841491446952
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc7_hfc_zoh5.db --out config/tuned/smc7_hfc_zoh5_tuned.yaml'
