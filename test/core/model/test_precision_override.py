"""``RADARSFD_PRECISION`` forces what ``auto`` resolves to, for a call, a loaded model and a whole process.

Why: ``auto`` follows the CPU (bfloat16 with AVX512_BF16 / AMX, else float32), so without the override
one machine only ever runs one of the two precisions. The suite is meant to pass under both; this
file proves the switch it relies on takes effect (and that a typo is refused, not read as ``auto``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.model.precision import PRECISION_ENV, auto_precision, forced_precision, resolve_precision

REPO = Path(__file__).resolve().parents[3]
FORCED = ("float32", "bfloat16")


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory) -> Path:
    """A tiny seeded pipeline saved without graphs, so ``backend auto`` runs torch at the resolved precision."""
    from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

    return make_tiny_pipeline(seed=2).save_pretrained(tmp_path_factory.mktemp("precision") / "tiny")


@pytest.mark.parametrize("forced", FORCED)
def test_the_variable_forces_auto_in_this_process(monkeypatch, tiny_dir, forced):
    """Each value turns ``auto`` into itself for a resolve call and for a model loaded with dtype auto."""
    monkeypatch.setenv(PRECISION_ENV, forced)
    assert forced_precision() == forced
    assert auto_precision("cpu") == resolve_precision("auto") == forced
    processor = FrameProcessor(tiny_dir, backend="torch", dtype="auto", torch_threads=1)
    assert processor.precision == forced
    # the loaded torch pipeline really computes in it: bf16 autocast on or off
    assert (processor.backend.pipeline.autocast_dtype is not None) == (forced == "bfloat16")


def test_the_forced_precisions_compute_differently(monkeypatch, tiny_dir):
    """Not only the label: the two forced runs give different BEVs for the same frame and seed."""
    radar = np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)
    bevs = {}
    for forced in FORCED:
        monkeypatch.setenv(PRECISION_ENV, forced)
        bevs[forced] = FrameProcessor(tiny_dir, backend="torch", torch_threads=1).densify_bev(radar).bev
    assert np.abs(bevs["float32"] - bevs["bfloat16"]).max() > 1e-5


@pytest.mark.parametrize("forced", FORCED)
def test_a_whole_run_inherits_it(tiny_dir, forced):
    """A child process (a node, a replay, a pytest run) started with the variable resolves auto to it."""
    code = ("from radarsfd_core.frame_processing import FrameProcessor\n"
            f"print(FrameProcessor({str(tiny_dir)!r}, backend='torch', torch_threads=1).precision)\n")
    env = dict(os.environ, **{PRECISION_ENV: forced})
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [forced]


def test_explicit_precision_and_other_machines_flags_ignore_it(monkeypatch):
    """Only ``auto`` on this machine is forced: an explicit precision, or flags of another CPU, are not."""
    monkeypatch.setenv(PRECISION_ENV, "bfloat16")
    assert resolve_precision("float32") == "float32"
    assert auto_precision("cpu", {"avx2"}) == resolve_precision("auto", "cpu", {"avx2"}) == "float32"
    monkeypatch.setenv(PRECISION_ENV, "float32")
    assert auto_precision("cpu", {"avx512_bf16"}) == "bfloat16"


@pytest.mark.parametrize("value", ["", "auto", "  auto "])
def test_unset_empty_or_auto_leaves_it_to_the_hardware(monkeypatch, value):
    monkeypatch.setenv(PRECISION_ENV, value)
    assert forced_precision() is None
    monkeypatch.delenv(PRECISION_ENV)
    hardware = auto_precision("cpu")
    monkeypatch.setenv(PRECISION_ENV, value)
    assert resolve_precision("auto") == hardware


@pytest.mark.parametrize("bad", ["fp16", "float16", "bf16", "FLOAT32"])
def test_a_bad_value_is_a_clear_error(monkeypatch, tiny_dir, bad):
    monkeypatch.setenv(PRECISION_ENV, bad)
    with pytest.raises(ConfigError, match=rf"{PRECISION_ENV}: expected 'float32' or 'bfloat16'.*got '{bad}'"):
        resolve_precision("auto")
    with pytest.raises(ConfigError, match=PRECISION_ENV):
        FrameProcessor(tiny_dir, backend="torch")
