# SMC3 gains tuned for the HFC, ZOH 5 ms (multistep), by:
#   pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh5.db --out config/tuned/smc3_hfc_zoh5_tuned.yaml
# 80 trials (tpe); best tuning objective 7.591. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 10.176 | 62.66 | 12.34 | 2.61 | 11 | 0 |
# | tuned | 7.670 | 64.65 | 3.38 | 0.72 | 5 | 0 |
controller: smc3
tuned_for:
  cylinder: hfc
  zoh_ms: 5
command: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh5.db --out config/tuned/smc3_hfc_zoh5_tuned.yaml
gains:
  omega:
    value: 28.900078596134495
    unit: rad/s
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh5.db --out config/tuned/smc3_hfc_zoh5_tuned.yaml'
  zeta:
    value: 0.6971264937424732
    unit: '1'
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh5.db --out config/tuned/smc3_hfc_zoh5_tuned.yaml'
  eps:
    value: 0.002387614447138897
    unit: m
    source: 'tuned: pneumatic-servo tune --controller smc3 --cylinder hfc --zoh-ms 5 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/tune14/smc3_hfc_zoh5.db --out config/tuned/smc3_hfc_zoh5_tuned.yaml'
