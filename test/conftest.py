"""Shared test set-up: one torch thread (2-core machine), the RadarHD root, rclpy once per run.

Precision: ``RADARSFD_PRECISION=float32|bfloat16`` forces what ``auto`` resolves to for the whole
run, node processes included (they inherit the environment); the suite is meant to pass under
both, e.g. ``RADARSFD_PRECISION=float32 make test`` on a CPU whose ``auto`` is bfloat16. The
header names the precision ``auto`` resolved to; a bad value stops the run before any test.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest

from radarsfd_core.io.datasets.radarhd import default_radarhd_root

REPO_ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "slow: takes more than ~30 s on the 2-core CPU")
    from radarsfd_core.errors import ConfigError
    from radarsfd_core.model.precision import forced_precision

    try:
        forced_precision()
    except ConfigError as err:  # a typo would otherwise fail half the suite, each test on its own
        raise pytest.UsageError(str(err)) from None
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # torch is a hard dependency; the model tests will report it
        pass


def pytest_report_header(config: pytest.Config) -> str:
    """Which precision this run's ``auto`` is, and why (hardware or RADARSFD_PRECISION)."""
    from radarsfd_core.model.precision import PRECISION_ENV, forced_precision, resolve_precision

    forced = forced_precision()
    why = f"{PRECISION_ENV}={forced}" if forced else "the CPU's flags"
    return f"radarsfd precision auto -> {resolve_precision('auto')} ({why})"


@pytest.fixture(scope="session")
def radarhd_root() -> Path:
    """The RadarHD data, or skip with the reason (CI machines carry ../shared)."""
    root = default_radarhd_root()
    if not (root / "dataset_5").is_dir():
        pytest.skip(f"RadarHD data not found at {root} (set RADARSFD_RADARHD)")
    return root


@pytest.fixture(scope="session")
def real_adc_dir() -> Path:
    """The real DCA1000 capture in ../shared/real_adc, or skip."""
    root = Path(os.environ.get("RADARSFD_REAL_ADC", REPO_ROOT.parent / "shared" / "real_adc")) / "iwr6843_dca1000"
    if not (root / "adc_data.bin").is_file():
        pytest.skip(f"real ADC capture not found at {root} (set RADARSFD_REAL_ADC)")
    return root


# -- a user's recording and the model fine-tuned on it (radarsfd pairs-from-bag, radarsfd finetune) ------
#: a fine-tune recipe for tests: the shipped one, on few pairs and few steps
FINETUNE_TEST_STEPS = 12


@pytest.fixture(scope="session")
def user_pairs(tmp_path_factory) -> Path:
    """A simulated 3 s recording of an unseen-family room as pairs-from-bag makes it: 0.5 s stretches,
    the 3rd held out, a 0.1 s guard gap."""
    from radarsfd_core.io.datasets.bag_pairs import pairs_from_bags
    from radarsfd_core.sim.recording import write_simulated_bag

    root = tmp_path_factory.mktemp("user_recording")
    write_simulated_bag(root / "hall_bag", 60, seed=3, family="hall")
    return pairs_from_bags([root / "hall_bag"], root / "pairs", stretch_s=0.5, gap_s=0.1, progress=False).out


@pytest.fixture(scope="session")
def finetune_test_recipe(tmp_path_factory) -> Path:
    from radarsfd_core.training.finetune import FINETUNE_RECIPE

    path = tmp_path_factory.mktemp("recipes") / "finetune_test.yaml"
    path.write_text(f"base: {FINETUNE_RECIPE}\n"
                    "data: {max_train_pairs: 24, max_val_frames: 6, val_every: 2}\n"
                    "training: {val_every_steps: 4, checkpoint_every_steps: 3, warmup_steps: 2, batch_size: 4}\n")
    return path


@pytest.fixture(scope="session")
def finetuned_model(user_pairs, finetune_test_recipe, tmp_path_factory):
    """The shipped model fine-tuned on ``user_pairs`` for FINETUNE_TEST_STEPS steps, one thread."""
    from radarsfd_core.training.finetune import finetune

    out = tmp_path_factory.mktemp("tuned") / "hall-tuned"
    return finetune(user_pairs, out, minutes=10, max_steps=FINETUNE_TEST_STEPS, threads=1, progress=False,
                    recipe=finetune_test_recipe)


@pytest.fixture(scope="session")
def finetune_test_steps() -> int:
    return FINETUNE_TEST_STEPS
