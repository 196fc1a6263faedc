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


#: Estimates of the real leg's links (issue: rigid-body leg): carbon tubes as slender rods.
RIGID_LINKS = dict(thigh_kg=0.25, thigh_com_m=0.175, thigh_inertia_kgm2=0.00255, shank_kg=0.20, shank_com_m=0.0325,
                   shank_inertia_kgm2=0.00672, crank_kg=0.10, crank_com_m=0.1425, crank_inertia_kgm2=0.000677,
                   coupler_kg=0.10, coupler_com_m=0.175, coupler_inertia_kgm2=0.00102)


@pytest.fixture(scope="session")
def rigid_model(robot_model):
    """robot.yaml's robot with the links' estimated masses (5.2 kg on the rail in all)."""
    from dataclasses import replace

    from hop_vmc.config import LinkParams
    return replace(robot_model, links=LinkParams(**RIGID_LINKS), trunk_mass_kg=4.55, foot_mass_kg=0.05)
