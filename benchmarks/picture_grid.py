"""Picture grid for a model card: radar input | ours | RadarHD | lidar on a few test frames.

    python benchmarks/picture_grid.py --predictions out/eval_preds --out models/NAME/test_frames.png
        [--radarhd ../shared/radarhd] [--method radarsfd] [--frames 6] [--seed 0]

Reads the images ``radarsfd evaluate --save-predictions DIR`` wrote (the exact images scored), draws
each as its RadarHD evaluation points in cartesian coordinates (x forward up the page, y left).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from radarsfd_core.io.datasets.radarhd import default_radarhd_root, load_png
from radarsfd_core.eval.metrics import polar_to_eval_points, score_polar_pair


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--predictions", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--radarhd", type=Path, default=None)
    ap.add_argument("--method", default="radarsfd")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    root = args.radarhd or default_radarhd_root()
    names = sorted(p.name for p in (args.predictions / args.method).glob("*.png"))
    rng = np.random.default_rng(args.seed)
    picks = sorted(rng.choice(len(names), size=min(args.frames, len(names)), replace=False))
    cols = [("radar input", "radar_input"), ("RadarSFD (ours, 1 frame)", args.method), ("RadarHD (41 frames)", "radarhd"),
            ("lidar", None)]
    fig, axes = plt.subplots(len(picks), len(cols), figsize=(3.2 * len(cols), 2.0 * len(picks)), squeeze=False)
    for row, i in enumerate(picks):
        traj, idx = names[i][:-4].split("_")
        lidar = load_png(root / f"dataset_5/test/lidar/L_{traj}_{idx}.png")
        for col, (title, method) in enumerate(cols):
            ax = axes[row, col]
            img = lidar if method is None else load_png(args.predictions / method / names[i])
            pts = polar_to_eval_points(img)
            ax.scatter(-pts[:, 1], pts[:, 0], s=0.3, c="k")
            label = title if row == 0 else ""
            if method is not None:
                s = score_polar_pair(img, lidar)
                label = f"{label}\nCD {s.cd:.2f} MHD {s.mhd:.2f}" if label else f"CD {s.cd:.2f} MHD {s.mhd:.2f}"
            ax.set_title(label, fontsize=8)
            ax.set_xlim(-10.8, 10.8)
            ax.set_ylim(0, 10.8)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
        axes[row, 0].set_ylabel(f"traj {traj} #{idx}", fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
