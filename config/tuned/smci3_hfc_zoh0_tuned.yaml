# SMCI3 gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh0.db --out config/tuned/smci3_hfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 8.436. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | published | 10.440 | 63.25 | 16.00 | 2.44 | 14 | 0 |
# | tuned | 8.229 | 64.67 | 15.94 | 0.78 | 3 | 0 |
controller: smci3
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh0.db --out config/tuned/smci3_hfc_zoh0_tuned.yaml
gains:
  omega:
    value: 2.3481046551822398
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh0.db --out config/tuned/smci3_hfc_zoh0_tuned.yaml'
  zeta:
    value: 5.347020791508176
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh0.db --out config/tuned/smci3_hfc_zoh0_tuned.yaml'
  eps:
    value: 0.014759000234969242
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci3_hfc_zoh0.db --out config/tuned/smci3_hfc_zoh0_tuned.yaml'
