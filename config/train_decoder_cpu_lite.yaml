# The cheaper of the two decoder candidates: as train_decoder_cpu.yaml, with one block instead of two
# at 128x256 (the decoder's most expensive level once the full-resolution stage is folded away).
# Started from the folded shipped decoder without its last 128x256 block, so it must be distilled.
#   radarsfd train-decoder --config config/train_decoder_cpu_lite.yaml [--resume]   # -> runs/decoder_cpu_lite/best
base: train_decoder_cpu.yaml
run_dir: runs/decoder_cpu_lite
model:
  preset: shuffle2_lite
  init: fold
training:
  lr: 3.0e-4          # a block is gone: more to learn than the folded ring of train_decoder_cpu.yaml
  warmup_steps: 100
  max_steps: 1500
  val_every_steps: 250
  checkpoint_every_steps: 250
