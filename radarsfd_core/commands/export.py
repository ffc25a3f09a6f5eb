"""``radarsfd export MODEL_DIR``: write the model's ONNX graphs and their manifest into the directory.

Example::

    radarsfd export models/radarsfd-cpu-fast-every-d2x4

Run it again after retraining or editing weights: loading compares the weights' sha256 with the
one recorded here and refuses stale graphs (docs/inference.md).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model_dir", type=Path, help="RadarSFD pipeline directory (pipeline_config.json, vae/, unet/, scheduler/)")


def run(args: argparse.Namespace) -> int:
    from radarsfd_core.defaults import resolve_model_dir
    from radarsfd_core.model.backends.graphs import export_graphs, verify_graphs

    model_dir = resolve_model_dir(args.model_dir)
    t0 = time.perf_counter()
    manifest_path = export_graphs(model_dir)
    manifest = verify_graphs(model_dir)
    size = sum(p.stat().st_size for p in manifest.graphs.values()) + manifest_path.stat().st_size
    for name, path in manifest.graphs.items():
        diff = manifest.raw["graphs"][name]["max_abs_diff_vs_torch"]
        print(f"{name:12s} {path}  ({path.stat().st_size / 1e3:.0f} kB, max |onnxruntime - torch| {diff:.2g})")
    print(f"wrote {manifest_path} ({size / 1e3:.0f} kB in all, weights shared with the safetensors; "
          f"{time.perf_counter() - t0:.0f} s)")
    return 0
