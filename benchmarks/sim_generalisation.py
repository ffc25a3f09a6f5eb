"""Real validation and simulated generalisation scores of several models, one table.

Usage::

    python benchmarks/sim_generalisation.py --out docs/results/sim_generalisation.json \
        --model default=models/radarsfd-cpu-fast-every-d2x4 --model tuned=runs/MY_RUN/best \
        --sim seen=cache/sim_eval_train --sim similar=cache/sim_eval_similar --sim unseen=cache/sim_eval_unseen

Each cell is one run of the real ``radarsfd evaluate`` (in this process): the real rows on the RadarHD
*train* split restricted to the validation trajectories 119, 126, 128, 133 (every 10th frame; never
the test split), the simulated rows on folders of ``radarsfd sim-pairs`` output (held-out seeds).
The radar input and CFAR rows are scored once per data set as references. Every model runs at its
own validated threshold and default sampling setting; float32.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from radarsfd_core.cli import main as radarsfd

VAL_TRAJS = "119,126,128,133"


def _named(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=PATH, got {text!r}")
    return name, value


def _evaluate(data_args: list[str], methods: str, model: str | None, out: Path) -> dict:
    argv = ["evaluate", *data_args, "--methods", methods, "--dtype", "float32", "--out", str(out), "--no-progress"]
    if model:
        argv += ["--model", model]
    if radarsfd(argv) != 0:
        raise SystemExit(f"radarsfd {' '.join(argv)} failed")
    return json.loads((out / "metrics.json").read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--model", type=_named, action="append", required=True, help="NAME=MODEL_DIR (repeat)")
    parser.add_argument("--sim", type=_named, action="append", default=[], help="NAME=PAIR_FOLDER (repeat)")
    parser.add_argument("--radarhd", default=None, help="RadarHD root (default: the evaluate default)")
    parser.add_argument("--every", type=int, default=10, help="real validation: every N-th frame (default 10)")
    args = parser.parse_args()

    real = (["--radarhd", args.radarhd] if args.radarhd else []) + ["--split", "train", "--trajs", VAL_TRAJS,
                                                                     "--every", str(args.every)]
    datasets = {"real_validation": real, **{f"sim_{name}": ["--pairs", folder] for name, folder in args.sim}}
    table: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for data_name, data_args in datasets.items():
            row: dict[str, dict] = {}
            ref = _evaluate(data_args, "radar_input,cfar", None, Path(tmp) / data_name / "reference")
            row.update({m: v for m, v in ref["methods"].items()})
            frames = ref["frames"]
            for model_name, model_dir in args.model:
                got = _evaluate(data_args, "radarsfd", model_dir, Path(tmp) / data_name / model_name)
                assert got["frames"] == frames
                row[model_name] = got["methods"]["radarsfd"]
            table[data_name] = {"frames": frames, "methods": row}
            print(f"{data_name} ({frames} frames): " + ", ".join(
                f"{m} {v['cd_mean']:.3f}/{v['mhd_mean']:.3f}" for m, v in row.items()), flush=True)
    result = {"models": dict(args.model), "sim_folders": dict(args.sim), "validation_trajectories": VAL_TRAJS,
              "every": args.every, "precision": "float32", "table": table}
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
