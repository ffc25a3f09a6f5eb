"""Which sampling setting to use, chosen on validation: steps x K x threshold, with reliability.

    python benchmarks/sampler_sweep.py --model models/radarsfd-cpu-fast-every-d2x4 --settings 1x1,1x4,2x4 \\
        --carried-thresholds --out docs/results/reliability_every_d2x4.json

For every (model, steps x K) the validation frames (every ``--every``-th frame of the held-out
*training* trajectories, never the test split) are densified once through ``FrameProcessor`` (the
node's path, default backend), every candidate threshold is scored with the RadarHD protocol, and at
the setting's best threshold the reliability of the published point confidence (within 0.1 m of a
lidar point) and of the occupancy cell probabilities is measured (``radarsfd_core.eval.reliability``).
``--carried-thresholds`` scores each setting at the threshold the model carries for it (what the
node publishes) instead of sweeping: the reliability a user of the shipped settings gets (a
carried ramp, ``point_threshold_far``, is scored as the ramp it is).
``--cell-sizes 0.1,0.2`` also measures the cells of coarser grids (the node's
``occupancy_resolution_m``), under ``cell_reliability_by_size``: a mapping node that wants
probabilities it can read as such may choose its cell size by them.
Writes the JSON, a markdown table, and two reliability diagrams next to the JSON (a third, of the
cell sizes, with ``--cell-sizes``).
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from radarsfd_core.eval.reliability import (
    ReliabilityCounts,
    cell_reliability_counts,
    plot_reliability,
    point_reliability_counts,
)
from radarsfd_core.eval.threshold_calibration import check_thresholds, score_ramps, validation_outputs
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.radar.geometry import point_threshold_rows
from radarsfd_core.training.validation import score_thresholds

DEFAULT_THRESHOLDS = "0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.3,0.4,0.5,0.6,0.7"


def parse_settings(text: str) -> list[tuple[int, int]]:
    """``"1x1,4x1,1x4"`` -> [(steps, K), ...]."""
    out = []
    for item in text.split(","):
        steps, k = item.lower().split("x")
        out.append((int(steps), int(k)))
    return out


def sweep_one(model: str, steps: int, k: int, thresholds: list[float] | None, every: int, radarhd: str | None,
              seed: int, cell_sizes: Sequence[float] = ()) -> dict:
    """One setting's validation sweep; ``thresholds`` None = only the threshold the model carries for it.

    ``cell_sizes``: further occupancy cell sizes (m) whose cell reliability is measured too.
    """
    processor = FrameProcessor(model, steps=steps, samples=k, seed=seed)
    far = None
    if thresholds is None:
        thresholds = [processor.settings.point_threshold]
        far = processor.settings.point_threshold_far
    t0 = time.perf_counter()
    outputs = validation_outputs(processor, radarhd, every, progress=True)
    wall_s = time.perf_counter() - t0
    if far is None:
        sweep = score_thresholds(outputs.bevs, outputs.lidars, thresholds)
        thr = float(sweep["threshold"])
        rows: float | np.ndarray = thr
    else:  # the carried ramp
        ramp = (float(thresholds[0]), float(far))
        summary = score_ramps(outputs.bevs, outputs.lidars, [ramp], progress=False)[ramp]
        sweep = dict(summary, threshold=ramp[0], per_threshold={f"{ramp[0]}:{ramp[1]}": summary})
        thr, rows = ramp[0], point_threshold_rows(*ramp)
    points, cells = ReliabilityCounts(), ReliabilityCounts()
    by_size = {float(size): ReliabilityCounts() for size in cell_sizes}
    for bev, spread, lidar in zip(outputs.bevs, outputs.spreads, outputs.lidars):
        point_reliability_counts(bev, spread, rows, lidar, points)
        cell_reliability_counts(bev, rows, lidar, cells, processor.settings.occupancy_resolution_m,
                                processor.settings.occupancy_extent_m, processor.settings.field_of_view_deg)
        for size, counts in by_size.items():
            cell_reliability_counts(bev, rows, lidar, counts, size, processor.settings.occupancy_extent_m,
                                    processor.settings.field_of_view_deg)
    return dict(
        model=Path(model).name, steps=steps, samples=k, seed=seed, backend=processor.backend.name,
        precision=processor.precision, frames=len(outputs.bevs), val_trajs=outputs.val_trajs, every=every,
        threshold=thr, **({} if far is None else {"threshold_far": float(far)}), cd_mean=sweep["cd_mean"], cd_median=sweep["cd_median"], mhd_mean=sweep["mhd_mean"],
        mhd_median=sweep["mhd_median"],
        per_threshold={str(t): v for t, v in sweep["per_threshold"].items()},
        inference_ms_median=float(np.median(outputs.inference_ms)), wall_s=wall_s,
        point_reliability=points.summary(), cell_reliability=cells.summary(),
        occupancy_resolution_m=processor.settings.occupancy_resolution_m,
        **({"cell_reliability_by_size": {str(size): c.summary() for size, c in by_size.items()}} if by_size else {}),
    )


def method_key(row: dict) -> str:
    """``radarsfd_cpu_s_1x4``: a row's key under ``methods`` (word characters only, as docs cite them)."""
    return re.sub(r"\W", "_", f"{row['model']}_{row['steps']}x{row['samples']}")


def methods_view(rows: list[dict]) -> dict[str, dict]:
    """The rows' best-threshold figures keyed by :func:`method_key`, the layout the docs cite."""
    return {method_key(r): {k: r[k] for k in ("cd_mean", "cd_median", "mhd_mean", "mhd_median", "threshold", "threshold_far")
                            if k in r} for r in rows}


def markdown(rows: list[dict]) -> str:
    lines = ["| model | steps | K | threshold | CD mean | CD median | MHD mean | MHD median | point ECE | cell ECE | model ms (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        threshold = r["threshold"] if r.get("threshold_far") is None else f"{r['threshold']} -> {r['threshold_far']}"
        lines.append(f"| {r['model']} | {r['steps']} | {r['samples']} | {threshold} | {r['cd_mean']:.3f} | "
                     f"{r['cd_median']:.3f} | {r['mhd_mean']:.3f} | {r['mhd_median']:.3f} | "
                     f"{r['point_reliability']['ece']:.3f} | {r['cell_reliability']['ece']:.4f} | "
                     f"{r['inference_ms_median']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", action="append", required=True, help="model directory (repeat; each takes the "
                        "--settings that follow it)")
    parser.add_argument("--settings", action="append", required=True, help="comma-separated STEPSxK, e.g. 1x1,1x4")
    parser.add_argument("--thresholds", default=DEFAULT_THRESHOLDS)
    parser.add_argument("--carried-thresholds", action="store_true",
                        help="score each setting at the model's own threshold for it, ignoring --thresholds")
    parser.add_argument("--cell-sizes", default="",
                        help="comma-separated further occupancy cell sizes in metres, e.g. 0.1,0.2")
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--radarhd", default=None)
    parser.add_argument("--out", type=Path, required=True, help="JSON path (plots and table beside it)")
    args = parser.parse_args()
    if len(args.model) != len(args.settings):
        parser.error("give one --settings after each --model")
    thresholds = None if args.carried_thresholds else check_thresholds([float(t) for t in args.thresholds.split(",")])
    cell_sizes = [float(c) for c in args.cell_sizes.split(",") if c.strip()]
    if any(not 0.0 < c <= 2.0 for c in cell_sizes):
        parser.error(f"--cell-sizes: expected sizes in (0, 2] metres, got {cell_sizes}")
    rows = []
    for model, settings in zip(args.model, args.settings):
        for steps, k in parse_settings(settings):
            row = sweep_one(model, steps, k, thresholds, args.every, args.radarhd, args.seed, cell_sizes)
            rows.append(row)
            print(f"{row['model']} {steps} step(s) K={k}: thr {row['threshold']} CD {row['cd_mean']:.4f} "
                  f"MHD {row['mhd_mean']:.4f} point ECE {row['point_reliability']['ece']:.3f} "
                  f"cell ECE {row['cell_reliability']['ece']:.4f} ({row['inference_ms_median']:.0f} ms/frame)",
                  flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    doc = dict(machine=dict(cpu=platform.processor() or platform.machine(), python=platform.python_version()),
               split="validation (held-out training trajectories)", rows=rows, methods=methods_view(rows))
    args.out.write_text(json.dumps(doc, indent=1))
    table = markdown(rows)
    args.out.with_suffix(".md").write_text(table + "\n")
    label = lambda r: f"{r['model']} {r['steps']}x{r['samples']}"  # noqa: E731
    plot_reliability({label(r): r["point_reliability"] for r in rows}, args.out.with_name(args.out.stem + "_points.png"),
                     "point confidence: fraction within 0.1 m of lidar (validation)")
    plot_reliability({label(r): r["cell_reliability"] for r in rows}, args.out.with_name(args.out.stem + "_cells.png"),
                     "occupancy cells: fraction holding lidar (validation)")
    if cell_sizes:
        curves = {f"{label(r)}, {r['occupancy_resolution_m']:g} m": r["cell_reliability"] for r in rows}
        curves.update({f"{label(r)}, {float(size):g} m": summary for r in rows
                       for size, summary in r["cell_reliability_by_size"].items()})
        plot_reliability(curves, args.out.with_name(args.out.stem + "_cell_sizes.png"),
                         "occupancy cells by cell size: fraction holding lidar (validation)")
    print(table)


if __name__ == "__main__":
    main()
