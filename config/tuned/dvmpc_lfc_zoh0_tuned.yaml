# DVMPC gains tuned for the LFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml
# 40 trials (tpe); best tuning objective 3.229. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 24.582 | 37.93 | 2.75 | 20.15 | 8 | 0 |
# | tuned | 3.815 | 22.64 | 5.92 | 1.07 | 3 | 0 |
controller: dvmpc
tuned_for:
  cylinder: lfc
  zoh_ms: 0
command: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml
gains:
  w_v:
    value: 3.936857566913522e-08
    unit: s^3/m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_du:
    value: 0.00046865510321538926
    unit: s m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_p:
    value: 1.8382494338759566e-19
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_ps:
    value: 2.0370811025507776e-16
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_lfc_zoh0.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
