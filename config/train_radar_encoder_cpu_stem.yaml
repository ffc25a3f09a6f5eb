# The cheapest radar-encoder candidate: as train_radar_encoder_cpu.yaml with no block at 128x32
# (the stem is that level's only work; ~2 ms in ONNX Runtime against ~10 ms for the vae encoder).
#   radarsfd train-radar-encoder --config config/train_radar_encoder_cpu_stem.yaml [--resume]
base: train_radar_encoder_cpu.yaml
run_dir: runs/radar_encoder_cpu_stem
model:
  preset: unshuffle2_stem
