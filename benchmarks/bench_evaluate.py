"""Time ``radarsfd evaluate`` on a fixed set of validation frames, this code against an earlier checkout.

Usage: python benchmarks/bench_evaluate.py OUT.json [--before DIR] [--every 50] [--repeats 1]

Each variant runs the real CLI as a subprocess on the same frames (RadarHD *train* split restricted
to the validation trajectories 119, 126, 128, 133; never the test split), methods radar_input,
cfar and radarsfd (the shipped model), engine default threads:

- ``before``: the code in ``--before DIR`` (e.g. ``git archive <commit> | tar -x -C DIR``), run with
  ``PYTHONPATH=DIR`` so its ``radarsfd_core`` is imported instead of this one; skipped without it.
- ``serial``: this code, one frame per model call, scored in the main process
  (``--batch-size 1 --workers 0``).
- ``default``: this code with its defaults (batched model calls, one scoring thread per CPU).

Variants are interleaved per repeat, so a change in machine load hits them alike. Reported: wall
seconds per frame (whole command, model loading included) and CPU seconds per frame (the command
and any processes it starts; on a machine shared with other jobs the steadier of the two), the
speed-up over ``before``, whether
``serial`` and ``default`` scored every frame identically, and the CD/MHD means of each. The machine
(CPU, cores, load average) is recorded; on a shared machine the figures vary from run to run.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TRAJS = "119,126,128,133"
METHODS = "radar_input,cfar,radarsfd"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _run(name: str, cmd: list[str], env: dict[str, str], cwd: Path, out: Path) -> dict[str, object]:
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(cmd + ["--out", str(out), "--no-progress"], env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and any processes it started
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"{name} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    metrics = json.loads((out / "metrics.json").read_text())
    rows = sorted((r["traj"], r["index"], r["method"], r["cd"], r["mhd"]) for r in csv.DictReader(open(out / "per_frame.csv")))
    return {"wall_s": wall, "cpu_s": cpu, "frames": metrics["frames"], "s_per_frame": wall / metrics["frames"],
            "cpu_s_per_frame": cpu / metrics["frames"], "load_average_at_start": load,
            "load_average_at_end": os.getloadavg()[0], "methods": metrics["methods"], "rows": rows}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON file to write")
    parser.add_argument("--before", type=Path, default=None, help="checkout of the code to compare against")
    parser.add_argument("--radarhd", type=Path, default=(REPO.parent / "shared" / "radarhd").resolve())
    parser.add_argument("--model", type=Path, default=REPO / "models/radarsfd-cpu-fast-every-d2x4")
    parser.add_argument("--every", type=int, default=50, help="keep frame indices divisible by N (default 50: 74 frames)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--variants", default="before,serial,default")
    args = parser.parse_args()

    common = ["evaluate", "--radarhd", str(args.radarhd), "--split", "train", "--trajs", TRAJS,
              "--every", str(args.every), "--methods", METHODS, "--model", str(args.model)]
    base_env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "PYTHONPATH")}
    variants: dict[str, tuple[list[str], dict[str, str], Path]] = {
        "serial": ([sys.executable, "-m", "radarsfd_core.cli", *common, "--batch-size", "1", "--workers", "0"], base_env, REPO),
        "default": ([sys.executable, "-m", "radarsfd_core.cli", *common], base_env, REPO),
    }
    if args.before is not None:  # run from inside it: ``python -m`` puts the working directory first on sys.path
        before = args.before.resolve()
        variants["before"] = ([sys.executable, "-m", "radarsfd_core.cli", *common], dict(base_env, PYTHONPATH=str(before)),
                              before)
    order = [v for v in args.variants.split(",") if v in variants]
    runs: dict[str, list[dict[str, object]]] = {v: [] for v in order}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for name in order:
                cmd, env, cwd = variants[name]
                r = _run(name, cmd, env, cwd, Path(tmp) / f"{name}_{rep}")
                runs[name].append(r)
                print(f"{name:<8} run {rep}: {r['wall_s']:7.1f} s wall, {r['cpu_s']:7.1f} s CPU, {r['frames']} frames, "
                      f"{r['s_per_frame']:.3f} s/frame wall, {r['cpu_s_per_frame']:.3f} CPU s/frame "
                      f"(load {r['load_average_at_start']:.1f} -> {r['load_average_at_end']:.1f})", flush=True)

    def median(values: list[float]) -> float:
        values = sorted(values)
        return values[len(values) // 2] if len(values) % 2 else 0.5 * (values[len(values) // 2 - 1] + values[len(values) // 2])

    summary: dict[str, object] = {}
    for name, rs in runs.items():
        summary[name] = {"s_per_frame_median": median([r["s_per_frame"] for r in rs]),
                         "s_per_frame_runs": [r["s_per_frame"] for r in rs],
                         "cpu_s_per_frame_median": median([r["cpu_s_per_frame"] for r in rs]),
                         "frames": rs[0]["frames"],
                         "methods": rs[0]["methods"], "load_average_at_start": [r["load_average_at_start"] for r in rs]}
    if "serial" in runs and "default" in runs:
        summary["default_scores_identical_to_serial"] = all(
            s["rows"] == d["rows"] for s, d in zip(runs["serial"], runs["default"]))
    if "before" in runs:
        for name in ("serial", "default"):
            if name in runs:
                summary[f"speedup_{name}_over_before"] = (summary["before"]["s_per_frame_median"]
                                                          / summary[name]["s_per_frame_median"])
                summary[f"cpu_ratio_{name}_over_before"] = (summary["before"]["cpu_s_per_frame_median"]
                                                            / summary[name]["cpu_s_per_frame_median"])
    summary["machine"] = {"cpu": _cpu_name(), "cores": os.cpu_count(), "python": platform.python_version(),
                          "note": "shared machine: other jobs ran during the measurement (see load averages)"}
    summary["command"] = " ".join(["radarsfd", *common])
    for key, value in summary.items():
        if key.startswith(("speedup", "cpu_ratio")) or key.endswith("identical_to_serial"):
            print(f"{key}: {value:.2f}" if isinstance(value, float) else f"{key}: {value}")
    for name in runs:
        m = summary[name]["methods"].get("radarsfd", {})
        print(f"{name:<8} median {summary[name]['s_per_frame_median']:.3f} s/frame wall, "
              f"{summary[name]['cpu_s_per_frame_median']:.3f} CPU s/frame; radarsfd CD mean {m.get('cd_mean', float('nan')):.4f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
