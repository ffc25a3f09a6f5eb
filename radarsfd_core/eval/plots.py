"""Pictures of scored frames: each method's points next to the lidar truth, in metres."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from radarsfd_core.eval.metrics import polar_to_eval_points
from radarsfd_core.radar.geometry import RANGE_MAX_M

__all__ = ["plot_frame_grid"]


def plot_frame_grid(samples: list[tuple[str, dict[str, np.ndarray]]], path: str | Path,
                    columns: Sequence[str] = ("radar_input", "cfar", "radarsfd", "lidar")) -> Path:
    """Rows = frames, columns = methods; each panel the scored points in metres (x forward = up, left = left)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(samples), len(columns), figsize=(3.0 * len(columns), 2.0 * len(samples) + 0.6),
                             squeeze=False, constrained_layout=True)
    for row, (label, images) in enumerate(samples):
        for col, name in enumerate(columns):
            ax = axes[row, col]
            pts = polar_to_eval_points(images[name])
            ax.scatter(pts[:, 1], pts[:, 0], s=0.3, c="k" if name == "lidar" else "tab:blue", linewidths=0)
            ax.set_xlim(RANGE_MAX_M, -RANGE_MAX_M)  # +y (left) drawn on the left
            ax.set_ylim(0, RANGE_MAX_M)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            if row == 0:
                ax.set_title(name, fontsize=9)
            if col == 0:
                ax.set_ylabel(f"{label}\nx (m)", fontsize=7)
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
