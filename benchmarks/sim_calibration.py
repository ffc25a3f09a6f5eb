"""Compare simulated radar BEVs with real RadarHD ``R_*.png`` images, statistically.

Both go through the same RadarHD-identical preprocessing (:func:`radarsfd_core.radar.preprocess.radar_bev`
for the simulated cubes; the real PNGs were made by RadarHD's own script). Measured per
frame, then summarised over frames:

- ``nonzero``: pixels > 0 of the 16,384 (the light threshold keeps cells >= 5 % of the max);
- ``hist``: intensity histogram of the nonzero pixels, 8 bins over 1..255;
- ``range_occupancy``: fraction of nonzero pixels in 8 range bands of 1.35 m;
- ``range_intensity``: mean nonzero intensity per band;
- ``azimuth_occupancy``: fraction of nonzero pixels in 7 azimuth sectors of 20 deg over +-70 deg;
- ``az_run`` / ``range_run``: mean length of runs of nonzero pixels along azimuth within a
  row / along range within a column (sidelobe streaks run along azimuth);
- ``wide_rows``: fraction of range rows whose nonzero run spans >= 20 of the ~50 populated
  columns (a bright target's angle sidelobes light up a whole row).

Usage::

    python benchmarks/sim_calibration.py [--real ROOT] [--frames-per-scene 12] [--out docs]

Writes ``docs/results/sim_calibration.json`` and ``docs/results/sim_calibration.png``. Without the real data
(``../shared/radarhd``) it reports the simulated numbers only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from radarsfd_core.radar.preprocess import radar_bev
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.recording import simulate_frames
from radarsfd_core.sim.scenes import FAMILY_SPLITS, generate_scene
from radarsfd_core.sim.trajectory import make_trajectory

N_BANDS = 8
SECTORS_DEG = np.arange(-70, 71, 20)


def _runs(mask_1d: np.ndarray) -> list[int]:
    padded = np.concatenate([[0], mask_1d.astype(np.int8), [0]])
    d = np.diff(padded)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return list(ends - starts)


def frame_stats(bev: np.ndarray) -> dict:
    nz = bev > 0
    vals = bev[nz]
    rows = np.arange(256)
    band = rows * N_BANDS // 256
    az = np.linspace(-90, 90, 64)
    sector = np.digitize(az, SECTORS_DEG) - 1  # -1 or 7 outside +-70
    n = max(int(nz.sum()), 1)
    az_runs = [r for row in nz for r in _runs(row)]
    range_runs = [r for col in nz.T for r in _runs(col)]
    widest = np.array([max(_runs(row), default=0) for row in nz])
    return {
        "nonzero": int(nz.sum()),
        "hist": np.histogram(vals, bins=8, range=(1, 256))[0] / n,
        "range_occupancy": np.bincount(band[np.nonzero(nz)[0]], minlength=N_BANDS) / n,
        "range_intensity": np.array([vals[band[np.nonzero(nz)[0]] == b].mean() if np.any(band[np.nonzero(nz)[0]] == b) else np.nan
                                     for b in range(N_BANDS)]),
        "azimuth_occupancy": np.array([np.sum(nz[:, sector == s]) for s in range(len(SECTORS_DEG) - 1)]) / n,
        "az_run": float(np.mean(az_runs)) if az_runs else 0.0,
        "range_run": float(np.mean(range_runs)) if range_runs else 0.0,
        "wide_rows": float(np.mean(widest >= 20)),
    }


def summarise(stats: list[dict]) -> dict:
    nz = np.array([s["nonzero"] for s in stats])
    out = {
        "frames": len(stats),
        "nonzero_mean": float(nz.mean()),
        "nonzero_median": float(np.median(nz)),
        "nonzero_p10": float(np.percentile(nz, 10)),
        "nonzero_p90": float(np.percentile(nz, 90)),
    }
    for key in ("hist", "range_occupancy", "range_intensity", "azimuth_occupancy"):
        out[key] = [round(float(v), 4) for v in np.nanmean(np.stack([s[key] for s in stats]), axis=0)]
    for key in ("az_run", "range_run", "wide_rows"):
        out[key] = round(float(np.mean([s[key] for s in stats])), 4)
    return out


def real_bevs(root: Path, n: int, seed: int = 0) -> list[np.ndarray]:
    from PIL import Image

    files = sorted((root / "dataset_5" / "train" / "radar").glob("R_*.png"))
    if not files:
        return []
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(files), size=min(n, len(files)), replace=False)
    return [np.asarray(Image.open(files[i])) for i in sorted(pick)]


def sim_bevs(families: list[str], seeds: list[int], frames_per_scene: int) -> tuple[list[np.ndarray], list[str], float]:
    cfg = default_radar_config()
    bevs, tags, t_sim = [], [], 0.0
    for family in families:
        for seed in seeds:
            scene = generate_scene(family, seed)
            traj = make_trajectory(scene, frames_per_scene * 10, seed)
            sub = traj._replace(**{k: v[::10] for k, v in traj._asdict().items()})  # every 0.5 s
            t0 = time.perf_counter()
            for f in simulate_frames(scene, sub, cfg, seed):
                bevs.append(radar_bev(f.cube, cfg))
                tags.append(f"{family}/{seed}/{f.index}")
            t_sim += time.perf_counter() - t0
    return bevs, tags, t_sim / max(len(bevs), 1)


def plot(real: list[np.ndarray], sim: list[np.ndarray], s_real: dict | None, s_sim: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_ex = 6
    fig = plt.figure(figsize=(16, 11))
    gs = fig.add_gridspec(3, n_ex)
    rng = np.random.default_rng(1)
    for row, (name, bevs) in enumerate((("real", real), ("sim", sim))):
        if not bevs:
            continue
        for i, k in enumerate(rng.choice(len(bevs), size=min(n_ex, len(bevs)), replace=False)):
            ax = fig.add_subplot(gs[row, i])
            ax.imshow(bevs[k], origin="lower", aspect="auto", cmap="viridis", extent=(-90, 90, 0, 10.8))
            ax.set_title(f"{name}: {int((bevs[k] > 0).sum())} px", fontsize=9)
            if i == 0:
                ax.set_ylabel("range (m)")
            ax.set_xlabel("azimuth (deg)", fontsize=8)
    panels = [("nonzero per frame", None), ("hist", "intensity bin (1..255, 8 bins)"),
              ("range_occupancy", "range band (1.35 m)"), ("azimuth_occupancy", "azimuth sector (20 deg, -70..70)")]
    axes = [fig.add_subplot(gs[2, i]) for i in range(4)]
    nz_r = [int((b > 0).sum()) for b in real]
    nz_s = [int((b > 0).sum()) for b in sim]
    axes[0].hist([nz_r, nz_s] if nz_r else [nz_s], bins=20, density=True, label=["real", "sim"] if nz_r else ["sim"])
    axes[0].set_title("nonzero pixels per frame (density)")
    axes[0].legend()
    for ax, (key, xlabel) in zip(axes[1:], panels[1:]):
        if s_real:
            ax.plot(s_real[key], "o-", label="real")
        ax.plot(s_sim[key], "s-", label="sim")
        ax.set_title(key)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--real", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "radarhd")
    ap.add_argument("--real-frames", type=int, default=400)
    ap.add_argument("--frames-per-scene", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    args = ap.parse_args(argv)

    real = real_bevs(args.real, args.real_frames) if args.real.exists() else []
    families = [f for fams in FAMILY_SPLITS.values() for f in fams]
    indoor = list(FAMILY_SPLITS["train"]) + list(FAMILY_SPLITS["similar"])
    sim, tags, per_frame = sim_bevs(indoor, list(range(args.seeds)), args.frames_per_scene)
    all_fams, _, _ = sim_bevs([f for f in families if f not in indoor], [0], args.frames_per_scene)
    s_real = summarise([frame_stats(b) for b in real]) if real else None
    s_sim = summarise([frame_stats(b) for b in sim])
    s_unseen = summarise([frame_stats(b) for b in all_fams])
    per_family = {}
    for fam in indoor:
        idx = [i for i, t in enumerate(tags) if t.startswith(fam + "/")]
        per_family[fam] = summarise([frame_stats(sim[i]) for i in idx])["nonzero_mean"]
    result = {"real": s_real, "sim_indoor": s_sim, "sim_unseen_families": s_unseen,
              "sim_nonzero_mean_per_family": per_family, "sim_seconds_per_frame": round(per_frame, 4)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sim_calibration.json").write_text(json.dumps(result, indent=1) + "\n")
    plot(real, sim, s_real, s_sim, args.out / "sim_calibration.png")
    json.dump(result, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
