# Stage 1: the 1-channel BEV autoencoder (TAESD family, preset bev_cpu, 0.42 M parameters), trained on
# lidar BEVs (binary label, 128 x 256 random crops) and radar BEVs. Every later stage keeps it frozen:
# its latent space is the one the U-Net denoises in.
#   radarsfd train-autoencoder --config recipes/default/01_autoencoder.yaml [--resume]   # -> runs/ae_cpu/best
run_dir: runs/ae_cpu
seed: 0
data:
  source: radarhd
  every: 2            # consecutive frames (50 ms) are nearly identical
  val_every: 10
  max_val_frames: 100
  lidar_target: binary
model:
  preset: bev_cpu     # enc 32 ch (1,2,2,2), dec 16 ch (2,2,2,0)
training:
  batch_size: 8
  lr: 1.0e-3
  warmup_steps: 100
  max_steps: 20000
  max_minutes: 25
  lidar_crop: [128, 256]
  radar_weight: 0.5
  latent_l2: 1.0e-4
  ema_decay: 0.0
  val_every_steps: 500
  checkpoint_every_steps: 500
  threads: 2
pixel_loss:
  l1: 1.0
  pos_weight: 5.0     # lidar BEVs are ~1 % occupied
  dice: 0.1
