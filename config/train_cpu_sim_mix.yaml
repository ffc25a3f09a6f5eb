# Simulated pairs in the training mix (docs/training.md section 9): train_cpu_sim_control.yaml plus
# domain-randomised simulated pairs of the simulator's train families (corridor, L-junction, room) as
# 20 % of the training pairs; validation stays on the real validation trajectories.
#   radarsfd sim-pairs --out cache/sim_train --split train --seeds 0:16 --pairs 8     # 384 pairs
#   radarsfd train --config config/train_cpu_sim_mix.yaml [--resume]       # -> runs/cpu_sim_mix/best
base: train_cpu_sim_control.yaml
run_dir: runs/cpu_sim_mix
data:
  sim_pairs: cache/sim_train
  sim_fraction: 0.2
