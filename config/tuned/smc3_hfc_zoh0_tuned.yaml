# SMC3 gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh0.db --out config/tuned/smc3_hfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 7.632. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | published | 10.021 | 62.66 | 14.88 | 2.20 | 13 | 0 |
# | tuned | 7.617 | 65.40 | 8.12 | 0.55 | 2 | 0 |
controller: smc3
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh0.db --out config/tuned/smc3_hfc_zoh0_tuned.yaml
gains:
  omega:
    value: 33.19315915349446
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh0.db --out config/tuned/smc3_hfc_zoh0_tuned.yaml'
  zeta:
    value: 1.4895472455923897
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh0.db --out config/tuned/smc3_hfc_zoh0_tuned.yaml'
  eps:
    value: 0.0019961860869641608
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 0 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh0.db --out config/tuned/smc3_hfc_zoh0_tuned.yaml'
