"""Plot a model's threshold sweep: validation CD + MHD of every (threshold at 0 m, at 10.8 m) pair.

    python benchmarks/plot_threshold_ramps.py models/radarsfd-cpu-fast-every-d2x4 docs/results/threshold_ramps_every_d2x4.png

Reads ``info.threshold_sweep`` of ``MODEL/pipeline_config.json`` as ``radarsfd calibrate-threshold
--far-thresholds ... --write`` stored it (``per_threshold``: the constants, ``per_ramp``: the rising
ramps, validation frames only) and draws the criterion's value over near x far, constants on the
diagonal, with the carried choice marked; beside it, the carried ramp and the best constant as
thresholds against range. No model is run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def sweep_grid(sweep: dict) -> tuple[list[float], list[float], np.ndarray]:
    """Near values, far values and the CD + MHD table (NaN where no candidate) of a stored sweep."""
    scores = {(float(k), float(k)): v for k, v in sweep["per_threshold"].items()}
    for key, v in sweep.get("per_ramp", {}).items():
        near, far = (float(x) for x in key.split(":"))
        scores[(near, far)] = v
    nears = sorted({n for n, _ in scores})
    fars = sorted({f for _, f in scores})
    table = np.full((len(nears), len(fars)), np.nan)
    for (near, far), v in scores.items():
        table[nears.index(near), fars.index(far)] = v["cd_mean"] + v["mhd_mean"]
    return nears, fars, table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="model directory with a stored ramp sweep")
    parser.add_argument("out", type=Path, help="PNG to write")
    args = parser.parse_args()
    config = json.loads((args.model / "pipeline_config.json").read_text())
    sweep = config.get("info", {}).get("threshold_sweep")
    if not sweep or "per_ramp" not in sweep:
        raise SystemExit(f"{args.model}: no ramp sweep stored (run radarsfd calibrate-threshold --far-thresholds ... --write)")
    nears, fars, table = sweep_grid(sweep)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    im = ax.imshow(table, origin="lower", aspect="auto", cmap="viridis_r")
    ax.set_xticks(range(len(fars)), [f"{f:g}" for f in fars], rotation=90)
    ax.set_yticks(range(len(nears)), [f"{n:g}" for n in nears])
    ax.set_xlabel("threshold at 10.8 m")
    ax.set_ylabel("threshold at 0 m")
    near, far = config["point_threshold"], config.get("point_threshold_far")
    far = near if far is None else far
    if near in nears and far in fars:
        ax.plot(fars.index(far), nears.index(near), "r*", markersize=14, label=f"carried: {near:g} -> {far:g}")
        ax.legend(loc="lower right")
    fig.colorbar(im, ax=ax, label=f"CD + MHD mean, m ({sweep['frames']} validation frames)")
    ax.set_title("validation CD + MHD per threshold ramp (diagonal: constant)")
    ranges = np.linspace(0.0, 10.8, 256)
    per = {float(k): v["cd_mean"] + v["mhd_mean"] for k, v in sweep["per_threshold"].items()}
    best = min(per, key=per.get)
    ax2.plot(ranges, near + (far - near) * ranges / 10.8, label=f"carried ramp {near:g} -> {far:g}")
    ax2.axhline(best, color="grey", linestyle="--", label=f"best constant {best:g}")
    ax2.set_xlabel("range, m")
    ax2.set_ylabel("point threshold (BEV value)")
    ax2.set_ylim(0, 1)
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="upper left")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
