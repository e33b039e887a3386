# SMCI7 gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 8.655. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | published | 10.181 | 64.29 | 14.23 | 2.23 | 13 | 0 |
# | tuned | 8.539 | 61.22 | 23.67 | 0.98 | 4 | 0 |
controller: smci7
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml
gains:
  omega:
    value: 1.5051975588737154
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml'
  zeta:
    value: 7.534672246195206
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml'
  eps:
    value: 0.003546145579702211
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml'
  beta:
    value: 0.045053367830541244
    unit: m s
    source: 'tuned: pneumatic-servo tune --controller smci7 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smci7_hfc_zoh0.db --out config/tuned/smci7_hfc_zoh0_tuned.yaml'
