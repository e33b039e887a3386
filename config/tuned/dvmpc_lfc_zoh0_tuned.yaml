# DVMPC gains tuned for the LFC, ZOH 0 ms (multistep), by:
#   pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml
# 80 trials (tpe); best tuning objective 2.412. Held-out scenarios (payloads 1.5, 2.8 kg x seeds 7 x the published plant and 1 perturbed (Monte Carlo seed 2)):
# | gains | objective | RMSE [mm] | SPS [1/s] | SSE [mm] | ts N/A steps | failed |
# |---|---|---|---|---|---|---|
# | default + fixed | 3.302 | 20.42 | 23.42 | 0.09 | 0 | 0 |
# | tuned | 2.411 | 20.05 | 4.09 | 0.20 | 0 | 0 |
controller: dvmpc
tuned_for:
  cylinder: lfc
  zoh_ms: 0
command: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml
gains:
  beam_decel:
    value: 5.0
    unit: m/s^2
    source: 'fixed (--gain or --gains, not tuned): pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  node_budget:
    value: 4500
    unit: '1'
    source: 'fixed (--gain or --gains, not tuned): pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_v:
    value: 8.212461922256872e-05
    unit: s^3/m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_du:
    value: 0.0015726578854179517
    unit: s m
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_p:
    value: 7.013219779945802e-18
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
  w_ps:
    value: 1.3246974647468384e-15
    unit: s^5 m^3 kg^-2
    source: 'tuned: pneumatic-servo tune --controller dvmpc --cylinder lfc --zoh-ms 0 --gain beam_decel=5 --gain node_budget=4500 --trials 80 --workers 2 --optuna-storage sqlite:////tmp/s9/dvmpc_lfc_zoh0_nb4500.db --out config/tuned/dvmpc_lfc_zoh0_tuned.yaml'
