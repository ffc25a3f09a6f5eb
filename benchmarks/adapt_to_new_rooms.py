"""Simulated users: adapt the shipped model to rooms and a radar it was not trained on, measured.

For each user (a scene family the model never saw, or another radar), the user's recording is a few
simulated bags at 20 Hz; the held-out trajectories are other bags of the same family (other scenes,
other walks), never used by ``pairs-from-bag`` or ``finetune``. The benchmark runs the product's two
commands with their defaults, exactly as a user would, then scores on the held-out trajectories:
the radar input, CFAR, the un-tuned default and the tuned model (RadarHD protocol, CD / MHD).

Stages (each skips what it finds done, so a rerun resumes)::

    python benchmarks/adapt_to_new_rooms.py record      # simulated bags           -> cache/adapt/bags
    python benchmarks/adapt_to_new_rooms.py pairs       # radarsfd pairs-from-bag  -> cache/adapt/pairs
    python benchmarks/adapt_to_new_rooms.py finetune    # radarsfd finetune        -> cache/adapt/models
    python benchmarks/adapt_to_new_rooms.py score       # held-out + RadarHD validation -> docs/results/adapt.json
    python benchmarks/adapt_to_new_rooms.py curve       # learning curves          -> docs/results/adapt_curve.{json,png}
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "cache" / "adapt"
IWR6843_JSON = ROOT.parent / "shared" / "real_adc" / "iwr6843_dca1000" / "mmwaveDevice.mmwave.json"
RATE_HZ = 20.0


class User(NamedTuple):
    """One simulated user: a scene family, a radar, the recording's bags and the held-out bags."""

    name: str
    family: str
    radar: str  # "awr1843" (RadarHD's config, the default) | "iwr6843" (../shared/real_adc, at 20 Hz)
    train_seeds: tuple[int, ...]
    train_seconds: float  # per bag
    heldout_seeds: tuple[int, ...]
    heldout_seconds: float  # per bag


USERS = (
    User("hall", "hall", "awr1843", (100, 101, 102, 103), 30.0, (200, 201), 15.0),
    User("outdoor", "outdoor", "awr1843", (100, 101, 102, 103), 30.0, (200, 201), 15.0),
    User("cluttered", "cluttered", "awr1843", (100, 101, 102, 103), 30.0, (200, 201), 15.0),
    User("office_iwr6843", "office", "iwr6843", (100, 101, 102, 103), 30.0, (200, 201), 15.0),
    # the hall user again after following its model card's advice (record more of the building): 4 minutes
    User("hall_4min", "hall", "awr1843", (100, 101, 102, 103, 104, 105, 106, 107), 30.0, (200, 201), 15.0),
)


def radar_config_file(radar: str) -> Path | None:
    """The radar config a user's bags are simulated with (None: the simulator's default, RadarHD's)."""
    if radar == "awr1843":
        return None
    from radarsfd_core.radar.config import load_radar_config, radar_config_to_yaml

    out = WORK / "configs" / "iwr6843_20hz.yaml"
    if not out.is_file():
        if not IWR6843_JSON.is_file():
            raise SystemExit(f"the IWR6843 user needs {IWR6843_JSON}")
        # the capture's chirp (60 GHz, 29.8 MHz/us, 512 samples at 4 Msps, 3 TX x 4 RX); 32 loops instead of
        # 85 so that a frame fits in 50 ms (255 chirps of 414 us do not)
        config = replace(load_radar_config(IWR6843_JSON), name="iwr6843_60ghz_20hz", num_loops=32,
                         frame_period_s=1.0 / RATE_HZ)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(radar_config_to_yaml(config))
    return out


def bag_dir(user: User, part: str, seed: int) -> Path:
    """Users of one family and radar share their bags (a longer recording extends a shorter one)."""
    owner = next(u for u in USERS if (u.family, u.radar) == (user.family, user.radar))
    return WORK / "bags" / owner.name / f"{part}_{seed}"


def record(users: list[User]) -> None:
    """Simulate every user's recording and held-out bags (``radarsfd simulate``)."""
    for user in users:
        config = radar_config_file(user.radar)
        for part, seeds, seconds in (("train", user.train_seeds, user.train_seconds),
                                     ("heldout", user.heldout_seeds, user.heldout_seconds)):
            for seed in seeds:
                out = bag_dir(user, part, seed)
                if (out / "metadata.yaml").is_file():
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                cmd = [sys.executable, "-m", "radarsfd_core.cli", "simulate", "--out", str(out), "--scene", user.family,
                       "--seed", str(seed), "--frames", str(int(round(seconds * RATE_HZ)))]
                if config is not None:
                    cmd += ["--config", str(config)]
                print("+", " ".join(cmd), flush=True)
                subprocess.run(cmd, check=True)


def cli(*args: str, threads: int | None = None) -> None:
    """``radarsfd ARGS`` in a child process, as a user runs it (one torch / BLAS thread when asked)."""
    env = dict(os.environ)
    if threads is not None:
        env.update(OMP_NUM_THREADS=str(threads), OPENBLAS_NUM_THREADS=str(threads))
    cmd = [sys.executable, "-m", "radarsfd_core.cli", *args]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True, env=env)


def pairs_dir(user: User) -> Path:
    return WORK / "pairs" / user.name


def eval_dir(user: User) -> Path:
    """The held-out trajectories as pair files (pairs-from-bag with no held-out part: all in train/)."""
    return WORK / "eval" / user.name / "train"


def make_pairs(users: list[User]) -> None:
    """``radarsfd pairs-from-bag`` on each user's recording (defaults) and on its held-out bags."""
    for user in users:
        if not pairs_dir(user).is_dir():
            cli("pairs-from-bag", *[str(bag_dir(user, "train", s)) for s in user.train_seeds], "--out",
                str(pairs_dir(user)), "--no-progress")
        if not eval_dir(user).parent.is_dir():
            cli("pairs-from-bag", *[str(bag_dir(user, "heldout", s)) for s in user.heldout_seeds], "--out",
                str(eval_dir(user).parent), "--heldout-fraction", "0", "--no-progress")


def model_dir(user: User, variant: str = "") -> Path:
    return WORK / "models" / f"{user.name}{variant}"


def run_parallel(jobs: list[list[str]], logs: list[Path], parallel: int = 2) -> None:
    """``radarsfd`` jobs, ``parallel`` at a time, one thread each (two at once share this 2-core CPU, so each
    fine-tune gets half of it: its figures are those of a slower machine than the one it ran on)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    pending = list(zip(jobs, logs))
    running: list[tuple[subprocess.Popen, Path]] = []
    while pending or running:
        while pending and len(running) < parallel:
            args, log = pending.pop(0)
            log.parent.mkdir(parents=True, exist_ok=True)
            print("+ radarsfd", " ".join(args), f"> {log}", flush=True)
            running.append((subprocess.Popen([sys.executable, "-m", "radarsfd_core.cli", *args], env=env,
                                             stdout=log.open("w"), stderr=subprocess.STDOUT), log))
        time.sleep(5)
        for proc, log in list(running):
            if proc.poll() is not None:
                running.remove((proc, log))
                if proc.returncode != 0:
                    raise SystemExit(f"failed ({proc.returncode}): see {log}")


def finetune_job(pairs: Path, out: Path, minutes: float | None = None) -> list[str]:
    """The user's second command with its defaults, one thread (see :func:`run_parallel`)."""
    args = ["finetune", "--pairs", str(pairs), "--out", str(out), "--threads", "1", "--no-progress"]
    return args + ([] if minutes is None else ["--minutes", str(minutes)])


def finetune_all(users: list[User]) -> None:
    todo = [u for u in users if not (model_dir(u) / "finetune.json").is_file()]
    run_parallel([finetune_job(pairs_dir(u), model_dir(u)) for u in todo],
                 [WORK / "logs" / f"finetune_{u.name}.log" for u in todo])


RADARHD_VALIDATION_EVERY = 10
RESULTS = ROOT / "docs" / "results" / "adapt.json"


def score_on_heldout(models: dict[str, Path], pairs: Path) -> dict[str, dict[str, float]]:
    """RadarHD-protocol summaries on a user's held-out trajectories: radar input, CFAR and each model."""
    from radarsfd_core.eval.evaluate import baseline_methods, evaluate_pair_files, model_method
    from radarsfd_core.frame_processing import FrameProcessor

    methods = baseline_methods()
    for name, directory in models.items():
        methods[name] = model_method(FrameProcessor(directory, backend="onnxruntime", torch_threads=2))
    return evaluate_pair_files(pairs, methods, progress=False).summary


def score_on_radarhd_validation(models: dict[str, Path]) -> dict[str, dict[str, float]]:
    """What tuning costs RadarHD: each model on RadarHD's validation trajectories (every 10th frame)."""
    from radarsfd_core.eval.evaluate import evaluate_radarhd, model_method
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.io.datasets.radarhd import default_radarhd_root, train_val_trajectories

    root = default_radarhd_root()
    _, val_trajs = train_val_trajectories(root)
    methods = {name: model_method(FrameProcessor(directory, backend="onnxruntime", torch_threads=2))
               for name, directory in models.items()}
    return evaluate_radarhd(root, methods, split="train", trajs=val_trajs, every=RADARHD_VALIDATION_EVERY,
                            include_radarhd=False, progress=False).summary


def beats(table: dict[str, dict[str, float]], tuned: str = "tuned") -> bool:
    """The issue's bar: CD mean and MHD mean below the radar input's and below the un-tuned default's."""
    return all(table[tuned][k] < table[o][k] for o in ("radar_input", "default") for k in ("cd_mean", "mhd_mean"))


def score(users: list[User]) -> None:
    from radarsfd_core.defaults import default_model_dir
    from radarsfd_core.run_conditions import run_conditions

    default = default_model_dir()
    results = json.loads(RESULTS.read_text()) if RESULTS.is_file() else {"users": {}}
    for user in users:
        report = json.loads((model_dir(user) / "finetune.json").read_text())
        table = score_on_heldout({"default": default, "tuned": model_dir(user)}, eval_dir(user))
        results["users"][user.name] = {
            "family": user.family, "radar": user.radar,
            "recording_s": report["pairs"]["recording_s"], "train_bags": len(user.train_seeds),
            "heldout_trajectories": [f"{user.family} seed {s}, {user.heldout_seconds:g} s" for s in user.heldout_seeds],
            "finetune": {"budget_minutes": report["budget_minutes"], "command_minutes": report["total_seconds"] / 60,
                         "steps": report["training"]["steps"], "best_step": report["training"]["best_step"],
                         "threads": report["training"]["threads"]},
            "heldout": table, "beats_radar_input_and_default": beats(table),
            "recording_heldout_part": report["heldout"]["methods"],
        }
        print(user.name, json.dumps({k: (round(v["cd_mean"], 3), round(v["mhd_mean"], 3)) for k, v in table.items()}))
    results["radarhd_validation"] = score_on_radarhd_validation(
        {"default": default, **{u.name: model_dir(u) for u in USERS if (model_dir(u) / "finetune.json").is_file()}})
    results["run_conditions"] = run_conditions(None)
    results["command"] = "python benchmarks/adapt_to_new_rooms.py record|pairs|finetune|score"
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS}")


CURVE_USER = "hall"
#: recording minutes of the learning curve: the first n bags of the user's recording (30 s each)
CURVE_BAGS = (1, 2)
#: fine-tune minutes of the learning curve, on the whole recording
CURVE_MINUTES = (5.0, 10.0)
CURVE_RESULTS = ROOT / "docs" / "results" / "adapt_curve.json"
CURVE_PLOT = ROOT / "docs" / "results" / "adapt_curve.png"


def curve(users: list[User]) -> None:
    """Held-out CD / MHD against minutes of recording and against fine-tune minutes (one user), plotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radarsfd_core.defaults import default_model_dir

    user = next(u for u in USERS if u.name == CURVE_USER)
    jobs, logs = [], []
    for n in CURVE_BAGS:
        pairs = WORK / "pairs_curve" / f"{user.name}_{n}bags"
        if not pairs.is_dir():
            cli("pairs-from-bag", *[str(bag_dir(user, "train", s)) for s in user.train_seeds[:n]], "--out", str(pairs),
                "--no-progress")
        if not (model_dir(user, f"_{n}bags") / "finetune.json").is_file():
            jobs.append(finetune_job(pairs, model_dir(user, f"_{n}bags")))
            logs.append(WORK / "logs" / f"finetune_{user.name}_{n}bags.log")
    for minutes in CURVE_MINUTES:
        if not (model_dir(user, f"_{minutes:g}min") / "finetune.json").is_file():
            jobs.append(finetune_job(pairs_dir(user), model_dir(user, f"_{minutes:g}min"), minutes))
            logs.append(WORK / "logs" / f"finetune_{user.name}_{minutes:g}min.log")
    run_parallel(jobs, logs)
    models = {f"{n}bags": model_dir(user, f"_{n}bags") for n in CURVE_BAGS}
    models.update({f"{m:g}min": model_dir(user, f"_{m:g}min") for m in CURVE_MINUTES})
    models.update(full=model_dir(user), default=default_model_dir())
    longer = [u for u in USERS if u.family == user.family and u.radar == user.radar and
              len(u.train_seeds) > len(user.train_seeds) and (model_dir(u) / "finetune.json").is_file()]
    models.update({u.name: model_dir(u) for u in longer})  # the same place recorded longer (its own user)
    table = score_on_heldout(models, eval_dir(user))
    full_minutes = json.loads((model_dir(user) / "finetune.json").read_text())["budget_minutes"]
    by_recording = [(n * user.train_seconds / 60, table[f"{n}bags"]) for n in CURVE_BAGS]
    by_recording.append((len(user.train_seeds) * user.train_seconds / 60, table["full"]))
    by_recording += [(len(u.train_seeds) * u.train_seconds / 60, table[u.name]) for u in longer]
    by_minutes = [(m, table[f"{m:g}min"]) for m in CURVE_MINUTES] + [(full_minutes, table["full"])]
    result = {"user": user.name, "heldout": table,
              "by_recording_minutes": [{"minutes": m, **t} for m, t in by_recording],
              "by_finetune_minutes": [{"minutes": m, **t} for m, t in by_minutes],
              "command": "python benchmarks/adapt_to_new_rooms.py curve"}
    CURVE_RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, series, xlabel in ((axes[0], by_recording, f"minutes of recording ({full_minutes:g} min fine-tune)"),
                               (axes[1], by_minutes, "fine-tune minutes (2-min recording)")):
        xs = [m for m, _ in series]
        for (key, label), colour in zip((("cd_mean", "CD mean"), ("mhd_mean", "MHD mean")), ("C0", "C1")):
            ax.plot(xs, [t[key] for _, t in series], "o-", color=colour, label=f"tuned, {label}")
            for ref, style in (("radar_input", ":"), ("default", "--")):
                ax.axhline(table[ref][key], linestyle=style, color=colour, linewidth=1,
                           label=f"{ref.replace('_', ' ')}, {label}")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"held-out {user.family} trajectories, metres")
    axes[1].legend(fontsize=7)
    fig.suptitle(f"Adapting to an unseen family ({user.family}): how much to record, how long to train")
    fig.tight_layout()
    fig.savefig(CURVE_PLOT, dpi=110)
    print(f"wrote {CURVE_RESULTS} and {CURVE_PLOT}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("stage", choices=("record", "pairs", "finetune", "score", "curve"))
    parser.add_argument("--users", default=",".join(u.name for u in USERS), help="comma-separated user names")
    args = parser.parse_args(argv)
    users = [u for u in USERS if u.name in args.users.split(",")]
    if args.stage == "record":
        record(users)
    elif args.stage == "pairs":
        make_pairs(users)
    elif args.stage == "finetune":
        finetune_all(users)
    elif args.stage == "score":
        score(users)
    elif args.stage == "curve":
        curve(users)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
