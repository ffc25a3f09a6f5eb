# Stage 9: the teacher's U-Net. Stage 8's cpu_lite U-Net fine-tuned with the latent MSE only (no pixel
# loss) on every training frame plus its left-right mirror (38,170 cached pairs). The run is kept at its
# best by validation CD (step 20,000), then blended with its start at the fixed alpha 0.5 (weight-space
# interpolation): the blend C is stage 10's teacher.
#   radarsfd train --config recipes/default/09_unet_every.yaml --build-cache-only   # resumable (meta.json n_done)
#   radarsfd train --config recipes/default/09_unet_every.yaml --max-steps 20000    # -> runs/lite_latent_only_every/best
#   radarsfd interpolate-unet runs/radarsfd-cpu-fast runs/lite_latent_only_every/best --alpha 0.5 --out runs/cand20_C_s20000
#   radarsfd calibrate-threshold --model runs/cand20_C_s20000 --every 10 --steps 2 --samples 4 \
#       --thresholds 0.05,0.1,0.125,0.15,0.175,0.2,0.225,0.25,0.275,0.3,0.4,0.5 --criterion cd+mhd --write
base: 02_denoiser.yaml
run_dir: runs/lite_latent_only_every
data:
  every: 1
  mirror: true
model:
  unet:
    preset: cpu_lite
    init: pretrained
    pretrained_path: runs/radarsfd-cpu-fast/unet   # stage 8's model
training:
  max_minutes: 240
  warmup_steps: 100
  autocast: none            # float32: faster than emulated bf16 on CPUs without AMX / AVX512_BF16
  val_every_steps: 500
  checkpoint_every_steps: 250
pixel_loss:
  weight: 0.0               # latent MSE only
validation:
  thresholds: [0.0005, 0.001, 0.002, 0.005, 0.01, 0.02]
  criterion: cd
