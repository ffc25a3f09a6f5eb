"""colcon (PyPI) builds the package like a ROS install, and its executables run from lib/<pkg>."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory) -> Path:
    """Build the repository with colcon into a temporary workspace; returns the install base."""
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent)) or shutil.which("colcon")
    if colcon is None:
        pytest.fail("colcon is not installed (requirements-dev.txt installs colcon-core and colcon-ros)")
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "radarsfd_ros"
    src.parent.mkdir()
    # copy the tracked sources only, so a stale build/ or .venv in the checkout cannot leak in
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True, text=True, check=True)
    for rel in files.stdout.splitlines():
        if not (REPO / rel).is_file():
            continue
        dst = src / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, dst)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    proc = subprocess.run(
        [colcon, "--log-base", "log", "build", "--base-paths", "src", "--build-base", "build", "--install-base", "install"],
        cwd=ws, env=env, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws / "install"


def installed_env(install: Path) -> dict[str, str]:
    """The environment of an activated venv plus `source install/setup.bash`: python3 on PATH is this
    interpreter (the executables start with ``#!/usr/bin/env python3``), prefix path and site-packages."""
    prefix = install / "radarsfd_ros"
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    env["AMENT_PREFIX_PATH"] = f"{prefix}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}".rstrip(os.pathsep)
    env["PYTHONPATH"] = f"{site}{os.pathsep}{env.get('PYTHONPATH', '')}".rstrip(os.pathsep)
    return env


def test_radarsfd_runs_from_lib_pkg(colcon_install):
    exe = colcon_install / "radarsfd_ros" / "lib" / "radarsfd_ros" / "radarsfd"
    assert exe.is_file() and os.access(exe, os.X_OK)
    env = installed_env(colcon_install)
    out = subprocess.run([str(exe), "--version"], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    printed = out.stdout.replace("\n", "")  # argparse wraps the version line
    assert str(colcon_install) in printed, f"ran the source tree, not the install: {printed}"
    share = subprocess.run(
        [sys.executable, "-c", "from ament_index_python.packages import get_package_share_directory as g; print(g('radarsfd_ros'))"],
        env=env, capture_output=True, text=True, timeout=60,
    )
    assert share.returncode == 0, share.stderr
    assert Path(share.stdout.strip()) == colcon_install / "radarsfd_ros" / "share" / "radarsfd_ros"
    assert (Path(share.stdout.strip()) / "package.xml").is_file()


def test_executables_use_the_python_on_path(colcon_install):
    """``[build_scripts] executable``: the shebang names no build-machine interpreter, so an apt Jazzy
    build runs with the venv python3 that holds torch; a python3 earlier on PATH is the one that runs."""
    lib = colcon_install / "radarsfd_ros" / "lib" / "radarsfd_ros"
    for exe in sorted(lib.iterdir()):
        first = exe.read_text(errors="replace").splitlines()[0]
        assert first == "#!/usr/bin/env python3", f"{exe.name}: shebang {first!r}"
    venv_bin = Path(sys.executable).parent  # this venv, as `source .venv/bin/activate` puts it first
    env = installed_env(colcon_install)
    env["PATH"] = f"{venv_bin}{os.pathsep}/usr/bin{os.pathsep}/bin"
    probe = "import sys, torch, diffusers; print(sys.prefix)"
    out = subprocess.run(["/usr/bin/env", "python3", "-c", probe], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and Path(out.stdout.strip()) == Path(sys.prefix), out.stderr
    ran = subprocess.run([str(lib / "radarsfd"), "--version"], env=env, capture_output=True, text=True, timeout=120)
    assert ran.returncode == 0, ran.stderr
