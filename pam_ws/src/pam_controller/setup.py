"""Build script of the ament_python package pam_controller (used by colcon; see package.xml)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "pam_controller"


def config_data_files() -> list[tuple[str, list[str]]]:
    """config/**/*.yaml into share/<pkg>/config/, keeping sub-folders (a new file needs a build).

    Globbed in the source folder: colcon runs this file from pam_ws/build/<pkg>, where a removed
    file can linger as a dangling symlink and would break the build.
    """
    source_dir = os.path.dirname(os.path.realpath(__file__))
    by_folder: dict[str, list[str]] = {}
    for path in sorted(glob("config/**/*.yaml", root_dir=source_dir, recursive=True)):
        by_folder.setdefault(os.path.dirname(path), []).append(path)
    return [(f"share/{PACKAGE_NAME}/{folder}", files) for folder, files in by_folder.items()]


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        *config_data_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="pam_ws maintainers",
    maintainer_email="maintainers@pam-ws.invalid",
    description=(
        "Tracking controllers (SMC, SMC with non-linear disturbance observer, PID) for "
        "pneumatic muscle actuators, as algorithms and thin ROS 2 nodes."
    ),
    license="Apache-2.0",
    entry_points={
        # One executable per node (lib/pam_controller/<name>), each "name = module:main".
        "console_scripts": [
            "observer_node = pam_controller.observer_node:main",
            "smc_node = pam_controller.smc_node:main",
            "safety_node = pam_controller.safety_node:main",
            "reference_node = pam_controller.reference_node:main",
            "recorder_node = pam_controller.recorder_node:main",
        ],
    },
)
