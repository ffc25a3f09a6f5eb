"""ament_python / pip packaging of radarsfd_ros (the ROS shell) and radarsfd_core (the library)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "radarsfd_ros"


def _tree(src: str, dest: str) -> list[tuple[str, list[str]]]:
    """data_files entries installing every file under ``src`` to ``dest/src/...``, keeping the tree."""
    return [
        (os.path.join(dest, root), sorted(os.path.join(root, f) for f in files))
        for root, _, files in sorted(os.walk(src))
        if files
    ]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["radarsfd_core", "radarsfd_core.*", "radarsfd_ros", "radarsfd_ros.*"]),
    package_data={"radarsfd_core": ["data/*.yaml", "data/radarhd_sample/**/*"]},  # radar config, demo sample
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config", glob("config/*.xml")),  # Fast DDS profile for large ADC frames
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
        *_tree("models", f"share/{PACKAGE}"),  # share/radarsfd_ros/models/<name>/... (defaults.default_model_dir)
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="RadarSFD maintainers",
    maintainer_email="radarsfd-maintainers@lists.radarsfd.org",
    description="Single-frame mmWave radar densification (RadarSFD) for ROS 2 Jazzy.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "radarsfd = radarsfd_core.cli:main",
            "densify_node = radarsfd_ros.densify_node:main",
            "bag_replay = radarsfd_ros.bag_replay:main",
            "bag_player = radarsfd_ros.bag_player:main",
            "densify_lifecycle_node = radarsfd_ros.densify_lifecycle_node:main",
            "static_transform = radarsfd_ros.static_transform:main",
        ],
    },
)
