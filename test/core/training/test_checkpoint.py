"""Training checkpoints: exact round trip, and every kind of damage is a CheckpointError, never a silent load."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from radarsfd_core.errors import CheckpointError
from radarsfd_core.training.checkpoint import (
    latest_checkpoint, load_checkpoint, module_tensors, save_checkpoint, tensors_sha256,
)
from radarsfd_core.training.loop import Ema


def _trained(seed: int = 0) -> tuple[dict[str, torch.nn.Module], torch.optim.Optimizer, Ema]:
    torch.manual_seed(seed)
    modules = {"net": torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(), torch.nn.Linear(16, 2))}
    opt = torch.optim.AdamW(modules["net"].parameters(), lr=1e-2)
    ema = Ema(modules, 0.9)
    for _ in range(2):
        opt.zero_grad()
        modules["net"](torch.randn(4, 8)).square().mean().backward()
        opt.step()
        ema.update()
    return modules, opt, ema


@pytest.fixture
def checkpoint(tmp_path) -> Path:
    modules, opt, ema = _trained()
    return save_checkpoint(tmp_path / "run", 2, modules, ema.shadow, opt, {"best_cd": 1.5, "ema_updates": 2})


def _load(path: Path):
    modules, opt, _ = _trained(seed=1)  # different weights, so a load that does nothing is visible
    return load_checkpoint(path, modules, opt), modules, opt


def test_round_trip_restores_weights_optimizer_and_ema(checkpoint):
    original, original_opt, original_ema = _trained()
    (state, ema_tensors), modules, opt = _load(checkpoint)
    assert state["step"] == 2 and state["best_cd"] == 1.5
    assert tensors_sha256(module_tensors(modules)) == tensors_sha256(module_tensors(original))
    for key, value in original_ema.shadow.items():
        assert torch.equal(ema_tensors[key], value)
    for a, b in zip(opt.state_dict()["state"].values(), original_opt.state_dict()["state"].values()):
        assert all(torch.equal(torch.as_tensor(a[k]), torch.as_tensor(b[k])) for k in a)
    assert set(state["sha256"]) == {"model.safetensors", "ema.safetensors", "optimizer.safetensors", "rng.safetensors"}
    assert latest_checkpoint(checkpoint.parent.parent) == checkpoint


@pytest.mark.parametrize("name", ["model.safetensors", "ema.safetensors", "optimizer.safetensors", "rng.safetensors"])
def test_truncated_file_is_checkpoint_error(checkpoint, name):
    data = (checkpoint / name).read_bytes()
    (checkpoint / name).write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=f"{name} is corrupt"):
        _load(checkpoint)


def test_one_changed_tensor_byte_is_checkpoint_error(checkpoint):
    path = checkpoint / "model.safetensors"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01  # the last byte of the last tensor: the file still parses, one weight changed
    path.write_bytes(bytes(data))
    assert len(load_file(str(path))) == 4  # safetensors alone would load it without complaint
    with pytest.raises(CheckpointError, match="model.safetensors is corrupt"):
        _load(checkpoint)


@pytest.mark.parametrize("edit", ["step", "best_cd", "lr"])
def test_edited_state_json_is_checkpoint_error(checkpoint, edit):
    path = checkpoint / "state.json"
    state = json.loads(path.read_text())
    if edit == "lr":
        state["optimizer"]["param_groups"][0]["lr"] = 1.0
    else:
        state[edit] = state[edit] + 1
    path.write_text(json.dumps(state, indent=1))
    with pytest.raises(CheckpointError, match="state.json was changed"):
        _load(checkpoint)


def test_unparsable_state_json_and_missing_files_are_checkpoint_errors(checkpoint):
    (checkpoint / "optimizer.safetensors").unlink()
    with pytest.raises(CheckpointError, match="optimizer.safetensors is missing"):
        _load(checkpoint)
    (checkpoint / "state.json").write_text('{"step": 2, ')
    with pytest.raises(CheckpointError, match="cannot read state.json"):
        _load(checkpoint)


def test_latest_naming_a_missing_checkpoint_is_an_error_not_a_fresh_start(checkpoint):
    (checkpoint.parent / "latest").write_text("step_0000099\n")
    with pytest.raises(CheckpointError, match="step_0000099, which does not exist"):
        latest_checkpoint(checkpoint.parent.parent)


def test_unhashed_checkpoint_of_an_older_version_loads_with_a_warning(checkpoint, caplog):
    """Checkpoints written before the hashes (the format is otherwise the same) must still resume."""
    path = checkpoint / "state.json"
    state = json.loads(path.read_text())
    del state["sha256"], state["state_sha256"]
    path.write_text(json.dumps(state))
    with caplog.at_level(logging.WARNING, logger="radarsfd.train"):
        (loaded, _), modules, _ = _load(checkpoint)
    assert loaded["step"] == 2 and "unverified" in caplog.text
    assert tensors_sha256(module_tensors(modules)) == tensors_sha256(load_file(str(checkpoint / "model.safetensors")))
    # without hashes a truncated file is still refused by the safetensors parser
    data = (checkpoint / "model.safetensors").read_bytes()
    (checkpoint / "model.safetensors").write_bytes(data[:100])
    with pytest.raises(CheckpointError, match="cannot read"):
        _load(checkpoint)
