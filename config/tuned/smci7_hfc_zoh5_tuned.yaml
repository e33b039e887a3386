# SMCI7 gains tuned for the HFC, ZOH 5 ms (multistep), by:
#   pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml
# 80 trials (tpe); best tuning objective 8.650. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 10.961 | 63.85 | 14.06 | 3.00 | 14 | 0 |
# | tuned | 8.968 | 61.39 | 22.03 | 1.29 | 7 | 0 |
controller: smci7
tuned_for:
  cylinder: hfc
  zoh_ms: 5
command: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml
gains:
  omega:
    value: 2.228505096429542
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml'
  zeta:
    value: 4.837219928118427
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml'
  eps:
    value: 0.005015111288924029
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml'
  beta:
    value: 0.04771323651802354
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh5.db --out config/tuned/smci7_hfc_zoh5_tuned.yaml'
