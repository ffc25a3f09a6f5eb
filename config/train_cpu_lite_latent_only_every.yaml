# Section 13's recipe (the latent-only loss on the default's cpu_lite U-Net, from radarsfd-cpu-fast's)
# on every training frame plus its left-right mirror: 38,170 cached pairs against section 13's 9,558.
# Its U-Net is then blended with radarsfd-cpu-fast's at the fixed alpha = 0.5, as section 14 did
# (docs/training.md "Not tried yet", item 10). The latent cache takes about 2 h 50 min on a 2-core CPU
# (3.7 pairs a second), less where section 13's cache is there (its 9,558 pairs are copied, not
# encoded); it is resumable, so build it first, across sessions if need be:
#   radarsfd train --config config/train_cpu_lite_latent_only_every.yaml --build-cache-only   # resumes from meta.json n_done
#   radarsfd train --config config/train_cpu_lite_latent_only_every.yaml [--resume]           # -> runs/lite_latent_only_every/best
#   radarsfd interpolate-unet models/radarsfd-cpu-fast runs/EVERY --alpha 0.5 --out models/NEW
base: train_cpu_lite_latent_only_x4.yaml
run_dir: runs/lite_latent_only_every
data:
  every: 1
  mirror: true
training:
  max_minutes: 240
