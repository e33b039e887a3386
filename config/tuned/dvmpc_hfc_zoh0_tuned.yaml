# DVMPC gains tuned for the HFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 7.739. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default + fixed | 7.467 | 59.72 | 10.50 | 0.72 | 4 | 0 |
# | tuned | 8.150 | 60.01 | 3.06 | 1.37 | 10 | 0 |
controller: dvmpc
tuned_for:
  cylinder: hfc
  zoh_ms: 0
command: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml
gains:
  beam_decel:
    value: 5.0
    unit: m/s^2
    source: 'fixed (--gain or --gains, not tuned): pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  node_budget:
    value: 4500
    unit: '1'
    source: 'fixed (--gain or --gains, not tuned): pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_v:
    value: 5.758354454964594e-06
    unit: s^3/m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_du:
    value: 0.0019305403374735223
    unit: s m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_p:
    value: 4.9558747088145134e-17
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
  w_ps:
    value: 6.760192897784461e-16
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder hfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_hfc_zoh0_nb4500.db --out config/tuned/dvmpc_hfc_zoh0_tuned.yaml'
