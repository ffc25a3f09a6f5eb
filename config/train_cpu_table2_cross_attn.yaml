# Table II on the CPU preset, conditioning row: radar-BEV tokens by cross-attention (cross-attention
# blocks at the two lowest resolutions of the small U-Net) instead of latent concatenation.
base: train_cpu_table2_concat.yaml
run_dir: runs/table2_cross_attn
model:
  conditioning: cross_attn
