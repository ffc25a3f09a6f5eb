"""Does thinning each wall to the centre of its range run lower the default's validation CD / MHD?

    .venv/bin/python benchmarks/range_thinning.py --out runs/range_thinning.json [--model DIR]
        [--every 10] [--widths 1,2,3,4,6,8] [--workers 1]

Post-processing only (docs/training.md, section 31). The model densifies every ``every``-th frame
of the *validation* trajectories of the training split (``train_val_trajectories``; never the test
split) once, at its default setting, through ``FrameProcessor``. For every width and every point
threshold of section 26's grids (15 constants and the 90 ramps from them to the far grid), the
points above the threshold are thinned by :func:`thin_range_runs` and scored with the RadarHD
protocol; the lowest sum of the CD and MHD means wins. Written: each candidate's summary on all
frames and on both halves of the split (trajectories 119 / 126 and 128 / 133), and the winner.
Not part of the product: on the shipped default it did not pass section 31's gate.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.metrics import score_polar_predictions, summarize
from radarsfd_core.eval.threshold_calibration import ramp_candidates, validation_outputs
from radarsfd_core.radar.geometry import mask_uint8, point_mask, point_threshold_rows

#: section 26's near grid and far grid
NEAR_GRID = (0.0005, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.7)
FAR_GRID = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
#: the two halves of the validation split that section 31's gate reads
HALVES = {"119/126": (119, 126), "128/133": (128, 133)}


def thin_range_runs(mask: np.ndarray, width: int) -> np.ndarray:
    """The pixels of ``mask`` within ``width`` pixels of the centre of their range run.

    A range run is a maximal stretch of True pixels along one azimuth column (axis -2 of
    ``mask``, ``(..., range, azimuth)``); of each, the pixels whose row ``r`` has
    ``|2 r - (start + end)| <= width`` are kept: the ``width`` pixels nearest its centre
    (``width + 1`` where the run's length and ``width`` differ in parity, so the kept part stays
    centred), the whole run where it is no longer than that.
    """
    if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 1:
        raise ValueError(f"width: expected an integer >= 1, got {width!r}")
    mask = np.asarray(mask, dtype=bool)
    n_range = mask.shape[-2]
    rows = np.arange(n_range, dtype=np.int32).reshape(n_range, 1)
    before = np.zeros_like(mask)
    before[..., 1:, :] = mask[..., :-1, :]
    after = np.zeros_like(mask)
    after[..., :-1, :] = mask[..., 1:, :]
    # each run's first row, carried down the run; its last row, carried up it
    start = np.maximum.accumulate(np.where(mask & ~before, rows, -1), axis=-2)
    end = np.flip(np.minimum.accumulate(np.flip(np.where(mask & ~after, rows, n_range), axis=-2), axis=-2), axis=-2)
    return mask & (np.abs(2 * rows - (start + end)) <= int(width))


def _candidates() -> list[tuple[float, float]]:
    """(near, far) of every constant (near = far) and ramp of the grids."""
    return [(t, t) for t in NEAR_GRID] + ramp_candidates(NEAR_GRID, FAR_GRID)


def _score_width(width: int, bevs: np.ndarray, lidars: np.ndarray) -> dict[tuple[float, float], list]:
    """Per-frame scores of every threshold candidate at one thinning width."""
    cands = _candidates()
    rows = {c: point_threshold_rows(*c) for c in cands}  # near = far is the constant's float
    scores: dict[tuple[float, float], list] = {c: [] for c in cands}
    for bev, lidar in zip(bevs, lidars):
        preds = {c: mask_uint8(thin_range_runs(point_mask(bev, rows[c]), width)) for c in cands}
        for c, score in score_polar_predictions(preds, lidar).items():
            scores[c].append(score)
    return scores


def main() -> None:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=Path, default=None, help="model directory (default: the shipped default)")
    ap.add_argument("--radarhd", type=Path, default=None, help="RadarHD dataset root")
    ap.add_argument("--every", type=int, default=10, help="every n-th validation frame (10: 372 frames)")
    ap.add_argument("--widths", default="1,2,3,4,6,8", help="comma-separated thinning widths, pixels")
    ap.add_argument("--workers", type=int, default=1, help="processes scoring widths side by side")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    from radarsfd_core.frame_processing import FrameProcessor

    widths = [int(w) for w in args.widths.split(",")]
    model = args.model if args.model is not None else default_model_dir()
    outputs = validation_outputs(FrameProcessor(model), args.radarhd, args.every)
    bevs, lidars = np.stack(outputs.bevs), np.stack(outputs.lidars)
    trajs = np.asarray(outputs.frame_trajs)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {w: pool.submit(_score_width, w, bevs, lidars) for w in widths}
        per_width = {w: f.result() for w, f in tqdm(futures.items(), desc="widths", unit="width")}
    results = {}
    for w, scores in per_width.items():
        for (near, far), frame_scores in scores.items():
            halves = {name: summarize([s for s, t in zip(frame_scores, trajs) if t in half])
                      for name, half in HALVES.items()}
            results[f"{w}:{near}:{far}"] = {**summarize(frame_scores), "halves": halves}
    best = min(results, key=lambda k: results[k]["cd_mean"] + results[k]["mhd_mean"])
    report = {"model": Path(model).name, "frames": len(bevs), "val_trajs": outputs.val_trajs, "every": args.every,
              "criterion": "cd+mhd", "chosen": best, "candidates": results}
    args.out.write_text(json.dumps(report, indent=1) + "\n")
    m = results[best]
    print(f"chosen width:near:far {best}: CD {m['cd_mean']:.4f} / MHD {m['mhd_mean']:.4f} ({len(bevs)} frames)")


if __name__ == "__main__":
    main()
