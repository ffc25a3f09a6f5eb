"""Training: configs, objective, optimizer state, the two CLIs (+ --resume), npz pairs, paper recipe.

Exact resume, SIGTERM, DDP and the data options are in test_trainer.py; checkpoint damage in test_checkpoint.py."""

from __future__ import annotations

import json
import math
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from radarsfd_core.cli import main as cli_main
from radarsfd_core.errors import ConfigError
from radarsfd_core.model.losses import PixelLoss, PixelLossConfig
from radarsfd_core.model.pipelines import RadarSFDPipeline
from radarsfd_core.training.checkpoint import flatten_optimizer, unflatten_optimizer
from radarsfd_core.training.config import DENOISER_DEFAULTS, load_config
from radarsfd_core.training.loop import StopFlag
from radarsfd_core.training.train_denoiser import DenoiserNet, DenoiserObjective, build_components, train_denoiser

REPO = Path(__file__).resolve().parents[3]
RECIPES = REPO / "recipes"
DEBUG = RECIPES / "debug.yaml"
# the command each recipe is run with names the defaults its config is merged over
_COMMAND = re.compile(r"radarsfd(?:_core\.cli)? (train-autoencoder|train-decoder|train-radar-encoder|distill-unet|train) "
                      r"--config (recipes/\S+\.yaml)")


def test_base_inheritance_and_unknown_keys(tmp_path):
    (tmp_path / "base.yaml").write_text("run_dir: a\ntraining: {batch_size: 3, lr: 0.1}\n")
    (tmp_path / "child.yaml").write_text("base: base.yaml\ntraining: {lr: 0.2}\n")
    cfg = load_config(tmp_path / "child.yaml", DENOISER_DEFAULTS)
    assert cfg["run_dir"] == "a" and cfg["training"]["batch_size"] == 3 and cfg["training"]["lr"] == 0.2
    assert cfg["training"]["max_steps"] == DENOISER_DEFAULTS["training"]["max_steps"]
    (tmp_path / "typo.yaml").write_text("base: base.yaml\ntraining: {bach_size: 3}\n")
    with pytest.raises(ConfigError, match="unknown key 'training.bach_size'"):
        load_config(tmp_path / "typo.yaml", DENOISER_DEFAULTS)
    (tmp_path / "cycle.yaml").write_text("base: cycle.yaml\n")
    with pytest.raises(ConfigError, match="base cycle"):
        load_config(tmp_path / "cycle.yaml", DENOISER_DEFAULTS)


def _recipe_command(path: Path) -> str:
    """The ``radarsfd`` command a recipe's own comments run it with, else its base's."""
    text = path.read_text()
    for command, named in _COMMAND.findall(text):
        if REPO / named == path:
            return command
    base = yaml.safe_load(text).get("base")
    assert base, f"{path.relative_to(REPO)} names no command to run it with, and has no base"
    return _recipe_command((path.parent / base).resolve())


def _base_depth(path: Path) -> int:
    base = yaml.safe_load(path.read_text()).get("base")
    return 0 if not base else 1 + _base_depth(path.parent / base)


@pytest.mark.parametrize("path", sorted(RECIPES.rglob("*.yaml")), ids=lambda p: str(p.relative_to(RECIPES)))
def test_every_recipe_loads_under_its_commands_defaults(path):
    """Each recipe resolves (no unknown key) under the defaults of the command it says it is run with,
    every recipe path its comments name is a file, and no chain of bases is deeper than two."""
    from radarsfd_core.training.config import (
        AE_DEFAULTS, DECODER_DEFAULTS, RADAR_ENCODER_DEFAULTS, UNET_DISTILL_DEFAULTS,
    )

    defaults = {"train": DENOISER_DEFAULTS, "train-autoencoder": AE_DEFAULTS, "train-decoder": DECODER_DEFAULTS,
                "train-radar-encoder": RADAR_ENCODER_DEFAULTS, "distill-unet": UNET_DISTILL_DEFAULTS}
    cfg = load_config(path, defaults[_recipe_command(path)])
    assert cfg["run_dir"]
    named = re.findall(r"recipes/[\w/]+\.yaml", path.read_text())
    assert all((REPO / n).is_file() for n in named), [n for n in named if not (REPO / n).is_file()]
    assert _base_depth(path) <= 2


def _debug_cfg(**model):
    cfg = load_config(DEBUG, DENOISER_DEFAULTS)
    cfg["model"].update(model)
    return cfg


@pytest.mark.parametrize("mode, conditioning", [("diffusion", "concat"), ("regressor", "concat"), ("diffusion", "cross_attn")])
def test_a_few_steps_lower_the_loss_on_a_fixed_batch(mode, conditioning):
    torch.manual_seed(0)
    cfg = _debug_cfg(mode=mode, conditioning=conditioning)
    comps = build_components(cfg)
    net = DenoiserNet(comps["unet"], comps["cond_encoder"])
    pixel = PixelLoss(PixelLossConfig.from_dict(cfg["pixel_loss"]))
    from contextlib import nullcontext

    objective = DenoiserObjective(cfg, comps["ddpm"], comps["vae"], pixel, nullcontext)
    g = torch.Generator().manual_seed(0)
    lidar = (torch.rand(4, 1, 256, 512, generator=g) > 0.98).float()
    radar = torch.rand(4, 1, 256, 64, generator=g)
    with torch.no_grad():
        from radarsfd_core.model.models.conditioning import encode_latent, radar_latent

        z0 = encode_latent(comps["vae"], lidar)
        rz = radar_latent(comps["vae"], radar, cfg["model"]["alignment"]) if conditioning == "concat" else None
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(6):
        loss, logs = objective(net, z0, rz, radar, lidar, torch.Generator().manual_seed(1))  # fixed noise
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(logs["loss"])
        assert set(logs) >= {"latent_mse", "pixel", "l1", "ssim", "dice", "loss"}
    assert losses[-1] < losses[0]
    assert not any(p.grad is not None for p in comps["vae"].parameters())  # frozen decoder, grads only through it


def test_optimizer_state_flattening_round_trip():
    m = torch.nn.Linear(3, 2)
    opt = torch.optim.AdamW(m.parameters(), lr=0.1)
    m(torch.ones(1, 3)).sum().backward()
    opt.step()
    tensors, rest = flatten_optimizer(opt)
    json.dumps(rest)
    assert all(isinstance(v, torch.Tensor) for v in tensors.values())
    opt2 = torch.optim.AdamW(m.parameters(), lr=0.5)
    unflatten_optimizer(opt2, tensors, rest)
    a, b = opt.state_dict(), opt2.state_dict()
    assert a["param_groups"] == b["param_groups"]
    for k in a["state"]:
        for name in a["state"][k]:
            assert torch.equal(torch.as_tensor(a["state"][k][name]), torch.as_tensor(b["state"][k][name]))


def test_stop_flag_budget_and_signal():
    assert StopFlag(max_minutes=0.0)()
    with StopFlag() as flag:
        assert not flag()
        os.kill(os.getpid(), signal.SIGTERM)
        assert flag() and flag.requested == "SIGTERM"


def test_npz_pairs_training_with_max_minutes_stop(tmp_path, make_npz_pairs):
    make_npz_pairs(tmp_path / "pairs")
    over = {"run_dir": str(tmp_path / "run"), "data": {"source": "npz", "npz_dir": str(tmp_path / "pairs"),
                                                        "every": 1, "val_every": 1, "max_val_frames": 2}}
    s = train_denoiser(DEBUG, progress=False, overrides=over)
    assert s["step"] == 4 and math.isfinite(s["best_cd"])
    pipe = RadarSFDPipeline.from_pretrained(tmp_path / "run" / "best")
    assert pipe(np.zeros((256, 64), np.uint8)).bev.shape == (256, 512)
    # a zero time budget stops at once, still with a checkpoint and a clean summary
    s2 = train_denoiser(DEBUG, resume=True, progress=False,
                        overrides=dict(over, training={"max_minutes": 0.0, "max_steps": 100}))
    assert s2["stopped_by"] == "max_minutes" and s2["step"] == 4


def test_cli_train_debug_then_resume(tmp_path, radarhd_root, capsys):
    run = tmp_path / "run"
    assert cli_main(["train", "--config", str(DEBUG), "--run-dir", str(run), "--no-progress"]) == 0
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_0000004"
    assert (run / "best" / "pipeline_config.json").is_file()
    rows = (run / "log.csv").read_text().splitlines()
    assert rows[0].startswith("step,elapsed_s,kind,loss") and any(",val," in r for r in rows)
    assert cli_main(["train", "--config", str(DEBUG), "--run-dir", str(run), "--no-progress",
                     "--resume", "--max-steps", "6"]) == 0
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_0000006"
    steps = [int(r.split(",")[0]) for r in (run / "log.csv").read_text().splitlines()[1:] if ",train," in r]
    assert steps == [1, 2, 3, 4, 5, 6]  # resumed at 5; a fresh start would have logged 1..4 again


def test_build_cache_only_is_not_cut_short_by_the_training_budget(tmp_path, make_npz_pairs):
    """``--build-cache-only`` builds the whole cache whatever ``training.max_minutes`` says; an
    explicit ``--max-minutes`` still bounds it (the build stops, saved, and resumes)."""
    make_npz_pairs(tmp_path / "pairs")
    config = tmp_path / "budget.yaml"
    config.write_text(f"base: {DEBUG}\n"
                      f"data: {{source: npz, npz_dir: {tmp_path / 'pairs'}, every: 1, val_every: 1, max_val_frames: 2}}\n"
                      "latent_cache: {batch_size: 1}\ntraining: {max_minutes: 0.0}\n")

    def build(run: str, *extra: str) -> dict:
        assert cli_main(["train", "--config", str(config), "--run-dir", str(tmp_path / run), "--no-progress",
                         "--build-cache-only", *extra]) == 0
        (cache,) = [d for d in (tmp_path / run / "latent_cache").iterdir() if d.is_dir()]
        return json.loads((cache / "meta.json").read_text())

    bounded = build("bounded", "--max-minutes", "0")
    assert bounded["n_done"] < bounded["n"]
    whole = build("whole")
    assert whole["n_done"] == whole["n"] > 1


def test_cli_train_autoencoder_debug_then_resume(tmp_path, radarhd_root):
    run = tmp_path / "ae"
    args = ["train-autoencoder", "--config", str(RECIPES / "debug_autoencoder.yaml"), "--run-dir", str(run),
            "--no-progress"]
    assert cli_main(args) == 0
    assert (run / "best" / "config.json").is_file() and (run / "best" / "val_scores.json").is_file()
    assert cli_main(args + ["--resume", "--max-steps", "6"]) == 0
    assert (run / "checkpoints" / "latest").read_text().strip() == "step_0000006"
    from radarsfd_core.model.models import load_autoencoder

    assert load_autoencoder(run / "best").config.scaling_factor == 1.0


def test_batch_larger_than_dataset_is_a_config_error(tmp_path, make_npz_pairs):
    make_npz_pairs(tmp_path / "pairs", n_files=2, n=2)
    over = {"run_dir": str(tmp_path / "run"), "data": {"source": "npz", "npz_dir": str(tmp_path / "pairs")}}
    with pytest.raises(ConfigError, match="batch_size: 4 exceeds the 1 training pairs"):
        train_denoiser(DEBUG, progress=False, overrides=over)


def test_cli_reports_config_errors(tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text("base: nonexistent.yaml\n")
    assert cli_main(["train", "--config", str(tmp_path / "bad.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_recipe_builds_and_runs_one_step_on_a_tiny_crop():
    """Marigold-size U-Net (random weights without a local Marigold dir), TAESD, concat, L1+SSIM."""
    cfg = load_config(RECIPES / "paper" / "paper.yaml", DENOISER_DEFAULTS)
    cfg["pixel_loss"]["lpips"] = 0.0  # no local LPIPS weights here (refusal is tested in test_losses)
    cfg["autoencoder"] = {"path": None, "preset": "taesd"}
    comps = build_components(cfg)
    assert comps["unet"].config.in_channels == 8 and comps["unet"].config.cross_attention_dim == 1024
    net = DenoiserNet(comps["unet"], comps["cond_encoder"])
    from contextlib import nullcontext

    objective = DenoiserObjective(cfg, comps["ddpm"], comps["vae"],
                                  PixelLoss(PixelLossConfig.from_dict(cfg["pixel_loss"])), nullcontext)
    objective.crop = [2, 2]
    z0 = torch.randn(1, 4, 8, 8)
    loss, logs = objective(net, z0, torch.randn(1, 4, 8, 8), None, torch.zeros(1, 1, 64, 64), torch.Generator())
    loss.backward()
    assert math.isfinite(logs["loss"]) and comps["unet"].conv_in.weight.grad is not None
