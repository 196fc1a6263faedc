"""ament_python package hop_driver (colcon build, or pip install -e for a plain virtual environment)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hop_driver"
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
    description="CANopen CiA 402 driver for the two Elmo drives of the leg.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "driver_node = hop_driver.node:main",
            "hop-can-log = hop_driver.canlog:main",
            "hop-commission = hop_driver.commission:main",
            "commission = hop_driver.commission:main",
        ],
        # python-can finds the interface by this name: can.Bus(interface="hop_unix", channel=PATH)
        "can.interface": [
            "hop_unix = hop_driver.unixbus:UnixSocketBus",
        ],
    },
)
