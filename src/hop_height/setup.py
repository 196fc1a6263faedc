"""ament_python package hop_height (colcon build, or pip install -e for a plain virtual environment)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hop_height"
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
    description="Hopping height planner: state machine, summit estimator, height map and the planner node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner_node = hop_height.node:main",
            "hop-target = hop_height.target:main",
            "hop-record = hop_height.record:main",
            "hop-bag = hop_height.bagtool:main",
            "hop-analyze = hop_height.analyze:main",
        ],
    },
)
