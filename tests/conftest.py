"""Shared fixtures. Every process the tests start talks DDS over loopback only, on a domain of
this test session's own (the network rule of this workplace)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"


@pytest.fixture(scope="session")
def robot_model():
    from hop_vmc.config import load_robot_model
    return load_robot_model(CONFIG / "robot.yaml")


@pytest.fixture(scope="session")
def geometry(robot_model):
    return robot_model.geometry


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    return Path(sys.executable).parent


@pytest.fixture(scope="session")
def rigid_model(robot_model):
    """robot.yaml's robot: its links are rigid bodies with mass (asserted, so the tests that take
    this fixture cannot silently fall back to the point-mass model)."""
    assert robot_model.links.mass_kg > 0.0 and robot_model.links.shank_inertia_kgm2 > 0.0
    return robot_model
