"""``radarsfd interpolate-unet``: a model whose U-Net lies between two U-Nets of one fine-tuning path.

    radarsfd interpolate-unet runs/radarsfd-cpu-fast runs/lite_latent_only_every/best --alpha 0.5 --out models/NEW

``NEW`` = the base model's parts with the U-Net ``(1 - alpha) * base + alpha * finetuned``
(weight-space interpolation, WiSE-FT), at the base's point threshold, with its ONNX graphs
exported. The two must share the U-Net architecture, the frozen autoencoder, the scheduler and the
pipeline settings. Calibrate the result as any new model (docs/training.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("base", type=Path, help="model directory whose parts (vae, radar encoder, decoder) are kept")
    parser.add_argument("finetuned", type=Path, help="model directory whose U-Net was fine-tuned from the base's")
    parser.add_argument("--alpha", type=float, required=True,
                        help="weight of the fine-tuned U-Net: 0 = the base, 1 = the fine-tuned one")
    parser.add_argument("--out", type=Path, required=True, help="new model directory (must not exist)")
    parser.add_argument("--no-export", action="store_true", help="skip writing the ONNX graphs")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.training.weight_interpolation import interpolate_unet_dirs

    out = interpolate_unet_dirs(args.base, args.finetuned, args.alpha, args.out, export=not args.no_export)
    print(f"wrote {out} (U-Net = {1 - args.alpha:g} x {args.base} + {args.alpha:g} x {args.finetuned}); "
          f"calibrate it: radarsfd calibrate-threshold --model {out} --write")
    return 0
