"""ament_python package hop_sim (colcon build, or pip install -e for a plain virtual environment)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hop_sim"
# The shared YAML files live in the workspace's config/; installed into share/<pkg>/config so that
# a colcon install tree finds them through the ament index.
CONFIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "config")

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [os.path.relpath(p) for p in sorted(glob(os.path.join(CONFIG, "*.yaml")))]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hop developers",
    maintainer_email="hop@example.org",
    description="The stand-ins for the robot (simulator, emulated CiA 402 drives, composed nodes); calibration.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = hop_sim.node:main",
            "hop-calibrate = hop_sim.calibrate:main",
            "hop-scenario = hop_sim.scenario:main",
            "hop-composed = hop_sim.composed:main",
            "hop-identify = hop_sim.identify_sim:main",
            "hop-emulated-drives = hop_sim.drives_process:main",
            "emulated_driver_node = hop_sim.emulated_driver:main",
            "hop-commission-emulated = hop_sim.commission_stand:main",
        ],
    },
)
