# Simulated pairs at a smaller share (docs/training.md section 9): train_cpu_sim_mix.yaml with 5 %
# of the training pairs simulated instead of 20 %.
#   radarsfd train --config config/train_cpu_sim_mix5.yaml [--resume]      # -> runs/cpu_sim_mix5/best
base: train_cpu_sim_mix.yaml
run_dir: runs/cpu_sim_mix5
data:
  sim_fraction: 0.05
