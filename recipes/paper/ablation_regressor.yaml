# Control: same-size plain regressor (one forward pass, t = T fixed, zero noisy input, same losses).
base: paper.yaml
run_dir: runs/ablation_regressor
model:
  mode: regressor
