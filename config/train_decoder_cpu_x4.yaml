# The cheapest candidate: two levels of the shipped decoder, then conv3x3 16 -> 16 at 64x128 and
# PixelShuffle(4) (no 128x256 level, no full-resolution stage). The head cannot be folded from the
# shipped decoder, so it starts random (the two levels start as the shipped ones).
# Measured: with this plain L1 loss it collapses to an almost empty BEV within 250 steps (validation
# CD 2.35, docs/inference.md#a-cheaper-decoder); train_decoder_cpu_x4_weighted*.yaml weight the occupied pixels.
#   radarsfd train-decoder --config config/train_decoder_cpu_x4.yaml [--resume]   # -> runs/decoder_cpu_x4/best
base: train_decoder_cpu.yaml
run_dir: runs/decoder_cpu_x4
model:
  preset: shuffle4
  init: levels
training:
  lr: 1.0e-3
  warmup_steps: 100
  max_steps: 3000
  max_minutes: 20
  val_every_steps: 250
  checkpoint_every_steps: 250
