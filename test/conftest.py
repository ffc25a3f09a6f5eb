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
