"""The shapes of /hop/leg_markers: rail, trunk, the four links, foot, ground (or stool) and the
virtual spring coloured by phase, in the world frame of leg_view.py. Pure Python: the planner node
turns each Shape into a visualization_msgs/Marker (same namespace and id every time, so a viewer
updates them in place).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hop_height.leg_view import LINKS, TrunkEstimate, linkage_points
from hop_vmc.kinematics import FloatArray, LegGeometry

FRAME_ID = "world"
#: The spring's colour in each phase (RGBA, 0-1); the trunk shows the same colour.
PHASE_RGBA = {"flight": (0.55, 0.55, 0.6, 1.0), "touchdown": (0.2, 0.45, 1.0, 1.0), "bottom": (1.0, 0.6, 0.1, 1.0),
              "takeoff": (0.9, 0.1, 0.1, 1.0), "liftoff": (0.3, 0.75, 0.2, 1.0)}
LINK_RGBA = {"thigh": (0.15, 0.15, 0.15, 1.0), "shank": (0.15, 0.15, 0.15, 1.0), "crank": (0.35, 0.35, 0.45, 1.0),
             "coupler": (0.35, 0.35, 0.45, 1.0)}
GROUND_RGBA = (0.55, 0.45, 0.35, 1.0)
RAIL_RGBA = (0.7, 0.7, 0.75, 0.6)

# drawing sizes [m]: what the picture looks like, not the robot's model
RAIL_X_M = -0.07            # the rail behind the hip
RAIL_TOP_M = 1.6
TRUNK_SIZE_M = (0.10, 0.12, 0.08)
LINK_WIDTH_M = 0.018
FOOT_DIAMETER_M = 0.04
GROUND_SIZE_M = (0.6, 0.3, 0.03)
SPRING_WIDTH_M = 0.006
SPRING_COILS = 8
SPRING_RADIUS_M = 0.02
TEXT_HEIGHT_M = 0.05


class Shape(NamedTuple):
    """One marker: kind is 'cube', 'sphere', 'cylinder', 'line_list', 'line_strip' or 'text'."""

    ns: str
    id: int
    kind: str
    position: tuple[float, float, float]            # centre [m] (lines: the origin)
    scale: tuple[float, float, float]               # size [m] (lines: x is the width)
    rgba: tuple[float, float, float, float]
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""


def _xyz(p: FloatArray) -> tuple[float, float, float]:
    return (float(p[0]), 0.0, float(p[1]))


def spring_points(hip: FloatArray, toe: FloatArray, coils: int = SPRING_COILS,
                  radius_m: float = SPRING_RADIUS_M) -> tuple[tuple[float, float, float], ...]:
    """A zigzag from hip to toe in the leg's plane [m]."""
    axis = toe - hip
    length = float(np.hypot(axis[0], axis[1]))
    if length <= 0.0:
        return (_xyz(hip), _xyz(toe))
    normal = np.array([-axis[1], axis[0]]) / length
    pts = [hip]
    n = 2 * coils
    for i in range(1, n):
        pts.append(hip + axis * (i / n) + normal * (radius_m if i % 2 else -radius_m))
    pts.append(toe)
    return tuple(_xyz(p) for p in pts)


def leg_shapes(geometry: LegGeometry, q_rad: FloatArray, estimate: TrunkEstimate, phase: str) -> list[Shape]:
    """Every marker of the leg in one state: joint angles [rad], the trunk estimate, the phase."""
    x = estimate.x_m   # 0 on the rail; on a boom the trunk (and the rail's stand-in) moves along x
    hip_world = np.array([x, estimate.hip_m])
    pts = linkage_points(geometry, np.asarray(q_rad, dtype=float)) + hip_world
    phase_rgba = PHASE_RGBA.get(phase, PHASE_RGBA["flight"])
    ground_z = estimate.ground_m
    shapes = [
        Shape("rail", 0, "cylinder", (x + RAIL_X_M, 0.0, 0.5 * (ground_z + RAIL_TOP_M)),
              (0.02, 0.02, max(0.05, RAIL_TOP_M - ground_z)), RAIL_RGBA),
        Shape("trunk", 0, "cube", (x, 0.0, estimate.hip_m), TRUNK_SIZE_M, phase_rgba),
        Shape("ground", 0, "cube", (x, 0.0, ground_z - 0.5 * GROUND_SIZE_M[2]), GROUND_SIZE_M, GROUND_RGBA),
        Shape("foot", 0, "sphere", _xyz(pts[4]), (FOOT_DIAMETER_M,) * 3, LINK_RGBA["shank"]),
        Shape("spring", 0, "line_strip", (0.0, 0.0, 0.0), (SPRING_WIDTH_M, 0.0, 0.0), phase_rgba,
              spring_points(pts[0], pts[4])),
        Shape("phase", 0, "text", (x, 0.0, estimate.hip_m + 0.15), (0.0, 0.0, TEXT_HEIGHT_M), phase_rgba,
              text=phase),
    ]
    for i, (name, (a, b)) in enumerate(LINKS.items()):
        shapes.append(Shape("links", i, "line_list", (0.0, 0.0, 0.0), (LINK_WIDTH_M, 0.0, 0.0), LINK_RGBA[name],
                            (_xyz(pts[a]), _xyz(pts[b]))))
    return shapes
