# What `radarsfd finetune` trains: a model's U-Net on a user's pairs (radarsfd pairs-from-bag), in that
# model's own latent space and through its own parts (its radar encoder makes the radar latent, its decoder
# the pixel loss's image), at the single step the model runs. Everything else (autoencoder, radar encoder,
# decoder, scheduler) stays frozen, so the tuned U-Net drops back into the model's directory. The command
# fills in run_dir, data.npz_dir / val_npz_dir, the model's paths and training.max_minutes.
seed: 0
data:
  source: npz
  every: 1
  val_every: 5               # held-out frames validated: every 5th (4 Hz of a 20 Hz recording)
  max_val_frames: 160
  max_train_pairs: 600       # evenly spaced over the recording (every 2.5th frame of 2 min at 20 Hz): neighbouring
                             # frames are near copies, and the latent cache of each pair and its mirror is paid
                             # out of the budget (about 10 pairs a second on 2 cores)
  mirror: true               # and each pair's left-right mirror: a few minutes of one building overfit within
                             # a few hundred steps without it (docs/adapt.md, "How the recipe was chosen")
  lidar_target: binary
latent_cache:
  enabled: true
  dir: null                  # RUN_DIR/latent_cache
  batch_size: 16
  encoder: onnxruntime       # the frozen encoder on ONNX Runtime: about 2x torch on a CPU
model:
  mode: diffusion
  conditioning: concat
  alignment: resize_latent
  unet:
    preset: cpu_lite
    init: pretrained
schedule:
  num_train_timesteps: 1000
  prediction_type: sample
  rescale_betas_zero_snr: true
  timestep_spacing: trailing
training:
  batch_size: 8
  lr: 3.0e-4
  warmup_steps: 50
  max_steps: 1000000         # the wall-time budget (--minutes) ends the run
  one_step_fraction: 1.0     # the model runs one step from x_T = 0: train exactly that input
  latent_mse_weight: 1.0
  pixel_crop: [16, 32]
  ema_decay: 0.99            # short runs: an EMA that follows within ~100 steps
  grad_clip: 1.0
  autocast: none             # float32: bf16 autocast gains nothing on most CPUs for a 2 M U-Net
  val_every_steps: 200        # the best held-out step is kept: validation is cheap (~160 frames)
  checkpoint_every_steps: 200
  keep_checkpoints: 1
pixel_loss:
  weight: 0.0                # latent MSE only: twice the steps a minute, and it adapted faster than with the
                             # pixel loss in the same minutes (docs/adapt.md)
inference:
  num_inference_steps: 1
  ensemble_size: 1
  init_noise: zero
validation:
  thresholds: [0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
  batch_size: 8
  criterion: cd+mhd
