"""The shared Trainer skeleton on real (tiny) runs: exact resume, SIGTERM before any checkpoint, 2-rank
DDP via torchrun, and the data / timestep options of the second CPU model (data.mirror, noisy_timesteps)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.training.checkpoint import load_checkpoint, tensors_sha256
from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
from radarsfd_core.training.data import BevDataset, make_sources
from radarsfd_core.training.train_denoiser import DenoiserObjective, build_components, train_denoiser

REPO = Path(__file__).resolve().parents[3]
DEBUG = REPO / "recipes" / "debug.yaml"


def _train_steps(csv_path: Path) -> list[int]:
    return [int(row.split(",")[0]) for row in csv_path.read_text().splitlines()[1:] if ",train," in row]


def _checkpoint_tensors(checkpoint: Path) -> dict[str, dict[str, torch.Tensor]]:
    return {name: load_file(str(checkpoint / f"{name}.safetensors")) for name in ("model", "ema", "optimizer")}


def test_two_steps_then_resume_two_equals_four_straight(tmp_path, make_npz_pairs, debug_overrides):
    # 12 training pairs / batch 4 = 3 steps an epoch: the resume lands mid-epoch and crosses an epoch
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=4, n=4)
    rare = dict(val_every_steps=1000, checkpoint_every_steps=1000)  # checkpoints only where a run ends
    shared_cache = {"latent_cache": {"dir": str(tmp_path / "cache")}}
    resumed, straight = tmp_path / "resumed", tmp_path / "straight"
    first = train_denoiser(DEBUG, progress=False, overrides=dict(
        debug_overrides(resumed, pairs, max_steps=2, **rare), **shared_cache))
    assert first["step"] == 2
    second = train_denoiser(DEBUG, resume=True, progress=False, overrides=dict(
        debug_overrides(resumed, pairs, max_steps=4, **rare), **shared_cache))
    assert second["resumed_from"].endswith("step_0000002") and second["step"] == 4
    train_denoiser(DEBUG, progress=False, overrides=dict(debug_overrides(straight, pairs, max_steps=4, **rare),
                                                          **shared_cache))
    # the resumed run continued (steps 3, 4 appended once), it did not start again from step 1
    assert _train_steps(resumed / "log.csv") == [1, 2, 3, 4]
    a, b = (run / "checkpoints" / "step_0000004" for run in (resumed, straight))
    tensors_a, tensors_b = _checkpoint_tensors(a), _checkpoint_tensors(b)
    for kind in ("model", "ema", "optimizer"):
        assert tensors_a[kind].keys() == tensors_b[kind].keys() and tensors_a[kind]
        for key in tensors_a[kind]:
            assert torch.equal(tensors_a[kind][key], tensors_b[kind][key]), f"{kind} {key} differs"
    state_a, state_b = (json.loads((c / "state.json").read_text()) for c in (a, b))
    for key in ("step", "ema_updates", "optimizer"):
        assert state_a[key] == state_b[key], key
    assert state_a["step"] == 4 and state_a["ema_updates"] == 4
    # both moved away from the initial weights: the equality is not two untouched models
    initial = build_components(load_config(DEBUG, DENOISER_DEFAULTS))["unet"].state_dict()
    assert any(not torch.equal(initial[k], tensors_a["model"]["unet." + k]) for k in initial)

    # a damaged checkpoint stops --resume with a CheckpointError, it never trains on from a silent load
    model_file = b / "model.safetensors"
    data = bytearray(model_file.read_bytes())
    data[-1] ^= 0x01
    model_file.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="model.safetensors is corrupt"):
        train_denoiser(DEBUG, resume=True, progress=False, overrides=dict(
            debug_overrides(straight, pairs, max_steps=6, **rare), **shared_cache))


@pytest.mark.slow
def test_sigterm_before_the_first_checkpoint_writes_one(tmp_path, make_npz_pairs):
    pairs = make_npz_pairs(tmp_path / "pairs")
    run = tmp_path / "run"
    config = tmp_path / "never_checkpoints.yaml"
    config.write_text(f"base: {DEBUG}\nrun_dir: {run}\n"
                      f"data: {{source: npz, npz_dir: {pairs}, every: 1, val_every: 1, max_val_frames: 2}}\n"
                      "training: {autocast: none, max_steps: 1000000, val_every_steps: 1000000, "
                      "checkpoint_every_steps: 1000000, log_every: 1}\n")
    proc = subprocess.Popen([sys.executable, "-m", "radarsfd_core.cli", "train", "--config", str(config), "--no-progress"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:  # start-up on a loaded 2-core machine can take minutes: a generous, explicit wait
        deadline = time.monotonic() + 600
        log_csv = run / "log.csv"
        while not (log_csv.is_file() and _train_steps(log_csv)):
            assert proc.poll() is None, "trainer exited before its first step"
            assert time.monotonic() < deadline, "trainer did not reach its first step within 600 s"
            time.sleep(0.2)
        assert not (run / "checkpoints").exists()  # nothing to fall back on: the signal must write it
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    summary = json.loads(out[out.index("{\n"):])
    assert summary["stopped_by"] == "SIGTERM" and summary["step"] >= 1
    latest = (run / "checkpoints" / "latest").read_text().strip()
    assert latest == f"step_{summary['step']:07d}"
    cfg = load_config(config, DENOISER_DEFAULTS)
    unet = build_components(cfg)["unet"]
    state, _ = load_checkpoint(run / "checkpoints" / latest, {"unet": unet}, None)  # verified against its sha256s
    assert state["step"] == summary["step"] == max(_train_steps(run / "log.csv"))


#: torchrun runs this instead of ``-m radarsfd_core.cli``: the same CLI, with an audit hook that records,
#: per rank, every write the Python runtime makes under the run directory (files opened for writing,
#: directories made, renames, removals), in ``$WRITES_DIR/rank<RANK>.json`` at exit. Why: ranks write
#: identical bytes (DDP keeps their weights equal), so the run directory alone cannot tell which rank
#: wrote it; the per-rank record can. (safetensors writes in Rust, so a checkpoint shows as its
#: ``.step_*.tmp`` directory being made and renamed, which the hook sees.)
RANK_WRITES_SHIM = """\
import atexit, json, os, sys

RUN, OUT, RANK = os.path.realpath(os.environ["RUN_DIR"]), os.environ["WRITES_DIR"], os.environ["RANK"]
WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
EVENTS = {"os.mkdir": 0, "os.rename": 0, "os.replace": 0, "os.remove": 0, "os.rmdir": 0, "os.symlink": 1,
          "os.truncate": 0, "shutil.rmtree": 0, "shutil.copyfile": 1, "shutil.move": 1}
writes = []


def under_run(path):
    try:
        path = os.path.realpath(os.fsdecode(path))
    except TypeError:  # a file descriptor
        return None
    return path if path == RUN or path.startswith(RUN + os.sep) else None


def hook(event, args):
    if event == "open":
        path, mode, flags = args
        if (isinstance(mode, str) and any(c in mode for c in "wax+")) or (mode is None and flags & WRITE_FLAGS):
            if (hit := under_run(path)) is not None:
                writes.append(["open", hit, mode if isinstance(mode, str) else f"flags={flags}"])
    elif event in EVENTS:
        if (hit := under_run(args[EVENTS[event]])) is not None:
            writes.append([event, hit, ""])


def dump():
    with open(os.path.join(OUT, f"rank{RANK}.json"), "w") as fh:
        json.dump(writes, fh)


sys.addaudithook(hook)
atexit.register(dump)
from radarsfd_core.cli import main  # noqa: E402

sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_two_rank_gloo_ddp_ranks_agree_and_only_rank_0_writes(tmp_path, make_npz_pairs):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=4, n=4)  # 12 training pairs, 6 per rank
    run, logs, writes_dir = tmp_path / "run", tmp_path / "torchrun_logs", tmp_path / "writes"
    writes_dir.mkdir()
    shim = tmp_path / "rank_writes_cli.py"
    shim.write_text(RANK_WRITES_SHIM)
    config = tmp_path / "ddp.yaml"
    config.write_text(f"base: {DEBUG}\nrun_dir: {run}\n"
                      f"data: {{source: npz, npz_dir: {pairs}, every: 1, val_every: 1, max_val_frames: 2}}\n"
                      "training: {autocast: none, max_steps: 3, val_every_steps: 1000, checkpoint_every_steps: 2, "
                      "device: cpu}\n")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "--log-dir", str(logs), "--redirects", "3",
           str(shim), "train", "--config", str(config), "--no-progress"]
    env = dict(os.environ, RUN_DIR=str(run), WRITES_DIR=str(writes_dir))
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900, env=env)
    outputs = {rank: "".join(p.read_text() for p in logs.glob(f"*/attempt_0/{rank}/std*.log")) for rank in (0, 1)}
    assert done.returncode == 0, done.stderr[-3000:] + outputs[0][-3000:] + outputs[1][-3000:]
    summaries = {}
    for rank in (0, 1):
        stdout = next(logs.glob(f"*/attempt_0/{rank}/stdout.log")).read_text()
        summaries[rank] = json.loads(stdout[stdout.index("{\n"):])
    assert [summaries[r]["rank"] for r in (0, 1)] == [0, 1]
    assert summaries[0]["step"] == summaries[1]["step"] == 3
    # DDP averaged the gradients: both ranks end on the same weights although they saw different pairs
    assert summaries[0]["weights_sha256"] == summaries[1]["weights_sha256"]
    checkpoint = Path(summaries[0]["checkpoint"])
    assert checkpoint.name == "step_0000003"
    assert tensors_sha256(load_file(str(checkpoint / "model.safetensors"))) == summaries[0]["weights_sha256"]
    # the run directory's contents: one log row per step, the kept checkpoints and artefacts
    assert _train_steps(run / "log.csv") == [1, 2, 3]
    assert sorted(p.name for p in (run / "checkpoints").glob("step_*")) == ["step_0000002", "step_0000003"]
    assert "checkpoint" not in summaries[1] and "final" not in summaries[1]
    assert (run / "best" / "pipeline_config.json").is_file() and (run / "final" / "pipeline_config.json").is_file()
    # ... and who wrote them, by each rank's own record: rank 0 all of it, rank 1 nothing. Two things
    # rank 1 does by design are not writes of its own: making the run directory (every rank does,
    # before it knows its role), and opening the latent cache rank 0 built (its lock, mkdir of the
    # existing cache directory, the arrays as r+ memmaps: ``prepare``, "the other ranks wait and open it")
    rank_writes = {r: json.loads((writes_dir / f"rank{r}.json").read_text()) for r in (0, 1)}
    run_path = os.path.realpath(run)

    def top(path: str) -> str:
        return Path(path).relative_to(run_path).parts[0]

    wrote = {r: {top(path) for _, path, _ in w if path != run_path} for r, w in rank_writes.items()}
    assert {"log.csv", "config.json", "checkpoints", "best", "final", "latent_cache"} <= wrote[0], rank_writes[0]
    assert any(event == "os.rename" and Path(path).name.startswith(".step_0000003") for event, path, _ in rank_writes[0])
    assert any(Path(path).name == "meta.json" and "w" in mode for _, path, mode in rank_writes[0])  # rank 0 built the cache
    outside_cache = [w for w in rank_writes[1] if w[1] != run_path and top(w[1]) != "latent_cache"]
    assert outside_cache == [], f"rank 1 wrote into the run directory: {outside_cache}"
    cache_writes = [w for w in rank_writes[1] if w[1] != run_path and top(w[1]) == "latent_cache"
                    and not (w[0] == "os.mkdir" or Path(w[1]).name == ".lock" or w[2] in ("r+", "r+b", "rb+"))]
    assert cache_writes == [], f"rank 1 wrote into rank 0's latent cache: {cache_writes}"


def test_mirrored_pair_equals_the_flipped_original(tmp_path, make_npz_pairs):
    pairs = make_npz_pairs(tmp_path / "pairs", n_files=3, n=4)
    data = {"source": "npz", "npz_dir": str(pairs), "every": 1, "val_every": 1}
    plain_train, plain_val = make_sources(dict(DENOISER_DEFAULTS["data"], **data))
    train, val = make_sources(dict(DENOISER_DEFAULTS["data"], mirror=True, **data))
    n = len(plain_train)
    assert len(train) == 2 * n and val.names() == plain_val.names()  # validation is never mirrored
    assert train.names()[:n] == plain_train.names() and train.names()[n:] == [f"{x}~mirror" for x in plain_train.names()]
    for i in range(n):
        radar, lidar = plain_train.load(i)
        mirrored_radar, mirrored_lidar = train.load(n + i)
        assert (radar[:, ::-1] != radar).any()  # random pairs: a flip that did nothing would be visible
        np.testing.assert_array_equal(mirrored_radar, radar[:, ::-1])  # the azimuth (column) axis flipped
        np.testing.assert_array_equal(mirrored_lidar, lidar[:, ::-1])
        np.testing.assert_array_equal(train.load(i)[0], radar)
    dataset = BevDataset(train)
    torch.testing.assert_close(dataset[n]["lidar"], dataset[0]["lidar"].flip(-1), rtol=0, atol=0)


def test_noisy_share_draws_only_the_listed_timesteps():
    cfg = load_config(DEBUG, DENOISER_DEFAULTS)
    listed = [999, 749, 499, 249]
    cfg["training"].update(noisy_timesteps=listed, one_step_fraction=0.5, pixel_crop=None)
    components = build_components(cfg)
    objective = DenoiserObjective(cfg, components["ddpm"], components["vae"], None, nullcontext)
    gen = torch.Generator().manual_seed(0)
    noisy = []
    for _ in range(50):
        t, n_one_step = objective.draw_timesteps(8, gen)
        assert n_one_step == 4 and (t[:4] == 999).all()
        noisy.extend(t[4:].tolist())
    assert set(noisy) == set(listed)  # all of them, and nothing else
    # the timesteps the model is called with during a training loss are those draws
    seen = []

    class Recorder(torch.nn.Module):
        def forward(self, noisy_latent, t, radar_z, radar_bev):
            seen.extend(t.tolist())
            return noisy_latent * torch.ones((), requires_grad=True)

    z0 = torch.randn(8, 4, 32, 64)
    for _ in range(10):
        objective(Recorder(), z0, None, None, None, gen)
    assert set(seen) <= set(listed) and len(seen) == 80
    # without the list the noisy share is uniform over 0..T-1
    cfg["training"]["noisy_timesteps"] = None
    uniform = DenoiserObjective(cfg, components["ddpm"], components["vae"], None, nullcontext)
    drawn = torch.cat([uniform.draw_timesteps(8, gen)[0][4:] for _ in range(50)])
    assert len(set(drawn.tolist()) - set(listed)) > 100
    cfg["training"]["noisy_timesteps"] = [1000]
    with pytest.raises(ConfigError, match="noisy_timesteps: expected timesteps in 0..999"):
        DenoiserObjective(cfg, components["ddpm"], components["vae"], None, nullcontext)
