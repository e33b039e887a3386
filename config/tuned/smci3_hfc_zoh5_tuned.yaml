# SMCI3 gains tuned for the HFC, ZOH 5 ms (multistep), by:
#   pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh5.db --out config/tuned/smci3_hfc_zoh5_tuned.yaml
# 80 trials (tpe); best tuning objective 8.139. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 10.845 | 63.78 | 12.47 | 3.16 | 11 | 0 |
# | tuned | 8.003 | 65.86 | 6.12 | 0.86 | 4 | 0 |
controller: smci3
tuned_for:
  cylinder: hfc
  zoh_ms: 5
command: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh5.db --out config/tuned/smci3_hfc_zoh5_tuned.yaml
gains:
  omega:
    value: 4.096248809024199
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh5.db --out config/tuned/smci3_hfc_zoh5_tuned.yaml'
  zeta:
    value: 3.6644608851075864
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh5.db --out config/tuned/smci3_hfc_zoh5_tuned.yaml'
  eps:
    value: 0.01940531841767383
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh5.db --out config/tuned/smci3_hfc_zoh5_tuned.yaml'
