# DVMPC gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml
# 40 trials (tpe); best tuning objective 12.486. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default | 14.198 | 64.05 | 6.38 | 6.72 | 12 | 0 |
# | tuned | 12.107 | 65.72 | 9.00 | 4.65 | 7 | 0 |
controller: dvmpc
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml
gains:
  w_v:
    value: 6.454652390157607e-05
    unit: s^3/m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_du:
    value: 2.51443396340514e-05
    unit: s m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_p:
    value: 2.2284823308369694e-17
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_ps:
    value: 9.27862331443545e-15
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --trials 40 --workers 2 --optuna-storage sqlite:////tmp/tune14/dvmpc_hfc_zoh0.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
