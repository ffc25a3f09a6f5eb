"""package.xml declares every import of the installed package under its rosdep key, and the shipped
rosdep file defines the keys the default rosdep database lacks (resolved with the real rosdep)."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
ROSDEP_YAML = REPO / "rosdep" / "radarsfd.yaml"
#: what colcon installs and runs: both Python packages and the launch files
INSTALLED_SOURCES = ("radarsfd_core", "radarsfd_ros", "launch")
OWN_PACKAGES = {"radarsfd_core", "radarsfd_ros"}

#: top-level import name -> rosdep key. A new third-party import must be added here AND to package.xml.
IMPORT_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "tqdm": "python3-tqdm",
    "matplotlib": "python3-matplotlib",
    "PIL": "python3-pil",
    "torch": "python3-torch-pip",
    "diffusers": "python3-diffusers-pip",
    "safetensors": "python3-safetensors-pip",
    "rosbags": "python3-rosbags-pip",
    "onnxruntime": "python3-onnxruntime-pip",
    "onnx": "python3-onnx-pip",
    "rclpy": "rclpy",
    "ament_index_python": "ament_index_python",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "builtin_interfaces": "builtin_interfaces",
    "std_msgs": "std_msgs",
    "geometry_msgs": "geometry_msgs",
    "sensor_msgs": "sensor_msgs",
    "nav_msgs": "nav_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "lifecycle_msgs": "lifecycle_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "rosgraph_msgs": "rosgraph_msgs",
}
#: keys of the default rosdep database (ros/rosdistro rosdep/python.yaml; ROS packages of Jazzy)
DEFAULT_DATABASE_KEYS = {
    "python3-numpy", "python3-scipy", "python3-yaml", "python3-tqdm", "python3-matplotlib", "python3-pil",
    "python3-pytest", "python3-onnxruntime-pip",
    "rclpy", "ament_index_python", "launch", "launch_ros", "builtin_interfaces", "std_msgs", "geometry_msgs", "sensor_msgs",
    "nav_msgs", "diagnostic_msgs", "lifecycle_msgs", "rcl_interfaces", "rosgraph_msgs",
}
_IMPORT_ERRORS = {"ImportError", "ModuleNotFoundError"}


def _optional(node: ast.Try) -> bool:
    """A ``try: import x / except ImportError`` block: an optional dependency (e.g. a driver's messages)."""
    for handler in node.handlers:
        names = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
        if any(isinstance(n, ast.Name) and n.id in _IMPORT_ERRORS for n in names):
            return True
    return False


def _imports(tree: ast.AST) -> set[str]:
    """Top-level names of every absolute, non-optional import in a module."""
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.Try) and _optional(node):
            for child in node.orelse + node.finalbody:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def package_imports() -> dict[str, list[str]]:
    """Third-party top-level import -> files importing it, over the installed sources."""
    found: dict[str, list[str]] = {}
    for top in INSTALLED_SOURCES:
        for path in sorted((REPO / top).rglob("*.py")):
            for name in _imports(ast.parse(path.read_text(encoding="utf-8"), str(path))):
                if name in sys.stdlib_module_names or name in OWN_PACKAGES or name == "__future__":
                    continue
                found.setdefault(name, []).append(str(path.relative_to(REPO)))
    return found


def declared_keys(kinds: tuple[str, ...] = ("depend", "exec_depend")) -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {el.text.strip() for kind in kinds for el in root.findall(kind)}


def test_every_import_is_a_declared_runtime_dependency():
    imports = package_imports()
    assert "torch" in imports and "rclpy" in imports, "the import scan found nothing: wrong source paths?"
    unmapped = {name: files[:3] for name, files in imports.items() if name not in IMPORT_KEYS}
    assert not unmapped, f"imports without a rosdep key (add them to IMPORT_KEYS and package.xml): {unmapped}"
    declared = declared_keys()
    missing = {IMPORT_KEYS[name]: files[:3] for name, files in imports.items() if IMPORT_KEYS[name] not in declared}
    assert not missing, f"package.xml lacks exec_depend for: {missing}"


def test_every_declared_key_has_a_rosdep_definition():
    custom = yaml.safe_load(ROSDEP_YAML.read_text(encoding="utf-8"))
    keys = declared_keys(("depend", "exec_depend", "build_depend", "buildtool_depend", "test_depend"))
    unknown = sorted(k for k in keys if k not in DEFAULT_DATABASE_KEYS and k not in custom)
    assert not unknown, f"package.xml keys neither in the default rosdep database nor in {ROSDEP_YAML.name}: {unknown}"


def test_rosdep_yaml_covers_the_custom_keys_with_the_requirements_packages():
    custom = yaml.safe_load(ROSDEP_YAML.read_text(encoding="utf-8"))
    assert isinstance(custom, dict) and custom, f"{ROSDEP_YAML} is empty or not a mapping"
    for key in ("python3-torch-pip", "python3-diffusers-pip", "python3-safetensors-pip", "python3-rosbags-pip",
                "python3-onnx-pip"):
        assert key in custom, key
    requirements = {line.split("=")[0].split(">")[0].split("<")[0].split("[")[0].strip().lower()
                    for line in (REPO / "requirements.txt").read_text().splitlines()
                    if line.strip() and not line.startswith(("#", "-"))}
    for key, rule in custom.items():
        for os_name in ("ubuntu", "debian"):
            packages = rule[os_name]["pip"]["packages"]
            assert packages, (key, os_name)
            for pkg in packages:
                assert pkg.lower() in requirements, f"{key}: pip package {pkg!r} is not in requirements.txt"


def test_requirements_keep_ros_wheels_apart():
    """A ROS machine installs requirements.txt only; the ros-jazzy-* wheels live in their own file."""
    plain = (REPO / "requirements.txt").read_text()
    assert "ros-jazzy" not in plain
    assert "ros-jazzy-rclpy" in (REPO / "requirements-ros-pypi.txt").read_text()
    assert "requirements-ros-pypi.txt" not in (REPO / "requirements-dev.txt").read_text()


@pytest.fixture(scope="module")
def rosdep_home(tmp_path_factory) -> dict[str, str]:
    """A rosdep cache holding only the shipped YAML (offline: an index without distributions)."""
    rosdep = shutil.which("rosdep", path=str(Path(sys.executable).parent))
    if rosdep is None:
        pytest.skip("rosdep is not installed in this environment (requirements-dev.txt installs it)")
    base = tmp_path_factory.mktemp("rosdep")
    (base / "sources.list.d").mkdir()
    (base / "sources.list.d" / "50-radarsfd.list").write_text(f"yaml {ROSDEP_YAML.as_uri()}\n")
    (base / "index-v4.yaml").write_text("type: index\nversion: 4\ndistributions: {}\n")
    env = dict(os.environ, ROSDEP_SOURCE_PATH=str(base / "sources.list.d"), ROS_HOME=str(base / "home"),
               ROSDISTRO_INDEX_URL=(base / "index-v4.yaml").as_uri(), ROS_DISTRO="jazzy", ROS_PYTHON_VERSION="3")
    out = subprocess.run([rosdep, "update"], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    env["RADARSFD_ROSDEP"] = rosdep
    return env


@pytest.mark.parametrize("os_name", ["ubuntu:noble", "debian:bookworm"])
def test_real_rosdep_resolves_the_custom_keys_to_pip(rosdep_home, os_name):
    custom = yaml.safe_load(ROSDEP_YAML.read_text(encoding="utf-8"))
    for key, rule in custom.items():
        out = subprocess.run([rosdep_home["RADARSFD_ROSDEP"], "resolve", key, f"--os={os_name}"], env=rosdep_home,
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stdout + out.stderr
        lines = [ln for ln in out.stdout.splitlines() if ln and not ln.startswith("#ROSDEP")]
        assert lines[0] == "#pip" and lines[1:] == rule["ubuntu"]["pip"]["packages"], (key, out.stdout)
