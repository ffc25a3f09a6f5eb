# Section 20's every-frame + mirror run (config/train_cpu_lite_latent_only_every.yaml, same seed,
# data and schedule) with its 38,170-pair latent cache encoded on ONNX Runtime: about 65 minutes on
# a 2-core AVX2 CPU instead of about 125 (benchmarks/bench_cache_encoder.py, 2.0x). The latents
# differ from the torch cache's by at most one float16 step, so this run rebuilds section 30's
# teacher C near-identically, not bit for bit (docs/training.md section 38).
#   radarsfd train --config config/train_cpu_lite_latent_only_every_ort.yaml --build-cache-only
#   radarsfd train --config config/train_cpu_lite_latent_only_every_ort.yaml --max-steps 20000 [--resume]
#   radarsfd interpolate-unet models/radarsfd-cpu-fast runs/lite_latent_only_every_ort/best --alpha 0.5 --out runs/cand38_C
base: train_cpu_lite_latent_only_every.yaml
run_dir: runs/lite_latent_only_every_ort
latent_cache:
  encoder: onnxruntime
