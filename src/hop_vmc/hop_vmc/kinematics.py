"""Kinematics of the parallelogram leg (paper section 3.2, Fig. 5a). Pure numpy, no ROS.

Frame: the hip frame, origin at the coaxial joint axis (point A), x forward, z up; the leg
moves in the x-z plane. A joint angle q is measured from the downward vertical, positive
towards +x, so a link of length L at angle q points along u(q) = (sin q, -cos q).

The thigh (L1) hangs from joint1 at q1; joint2 drives the crank (L4) at q2, the coupler (L3 = L1)
closes the parallelogram, so the shank (L2) is always parallel to the crank. The toe is

    p(q) = L1 u(q1) + L2 u(q2)

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class WorkspaceError(ValueError):
    """A leg target outside the usable workspace, or not a finite number."""


@dataclass(frozen=True)
class LegGeometry:
    """Link lengths and the usable workspace of the leg.

    The usable leg length is [min_length_m, max_length_m] with max_length_m < l1_m + l2_m,
    because the polar Jacobian is singular with the leg straight.
    """

    l1_m: float = 0.35
    l2_m: float = 0.35
    l3_m: float = 0.35
    l4_m: float = 0.285
    min_length_m: float = 0.22
    max_length_m: float = 0.66
    max_angle_rad: float = 0.6

    def __post_init__(self) -> None:
        for name in ("l1_m", "l2_m", "l3_m", "l4_m", "min_length_m", "max_length_m", "max_angle_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"LegGeometry.{name} must be a positive finite number, got {value}")
        if not np.isclose(self.l3_m, self.l1_m):
            raise ValueError(
                f"LegGeometry.l3_m ({self.l3_m}) must equal l1_m ({self.l1_m}) for a parallelogram")
        if self.l4_m >= self.l2_m:
            raise ValueError(f"LegGeometry.l4_m ({self.l4_m}) must be shorter than l2_m ({self.l2_m})")
        reach = self.l1_m + self.l2_m
        lowest = abs(self.l1_m - self.l2_m)
        if not lowest < self.min_length_m < self.max_length_m < reach:
            raise ValueError(
                f"LegGeometry needs |l1-l2| = {lowest:.3f} < min_length_m ({self.min_length_m}) < "
                f"max_length_m ({self.max_length_m}) < l1+l2 = {reach:.3f} m")
        if self.max_angle_rad >= np.pi / 2:
            raise ValueError(f"LegGeometry.max_angle_rad must be below pi/2, got {self.max_angle_rad}")


class LegPolar(NamedTuple):
    """Polar leg state: length [m], angle [rad] and their rates."""

    length_m: FloatArray
    angle_rad: FloatArray
    length_rate_m_s: FloatArray
    angle_rate_rad_s: FloatArray


def link_direction(q_rad: FloatArray) -> FloatArray:
    """u(q) = (sin q, -cos q), stacked on a new last axis."""
    return np.stack((np.sin(q_rad), -np.cos(q_rad)), axis=-1)


def forward_kinematics(geometry: LegGeometry, q_rad: FloatArray) -> FloatArray:
    """Toe position p = L1 u(q1) + L2 u(q2) in the hip frame [m], shape (..., 2) as (x, z)."""
    q = np.asarray(q_rad, dtype=float)
    q1, q2 = q[..., 0], q[..., 1]
    x = geometry.l1_m * np.sin(q1) + geometry.l2_m * np.sin(q2)
    z = -geometry.l1_m * np.cos(q1) - geometry.l2_m * np.cos(q2)
    return np.stack((x, z), axis=-1)


def cartesian_jacobian(geometry: LegGeometry, q_rad: FloatArray) -> FloatArray:
    """J = dp/dq, shape (..., 2, 2): rows (x, z), columns (q1, q2)."""
    q = np.asarray(q_rad, dtype=float)
    q1, q2 = q[..., 0], q[..., 1]
    jac = np.empty(q.shape[:-1] + (2, 2))
    jac[..., 0, 0] = geometry.l1_m * np.cos(q1)
    jac[..., 0, 1] = geometry.l2_m * np.cos(q2)
    jac[..., 1, 0] = geometry.l1_m * np.sin(q1)
    jac[..., 1, 1] = geometry.l2_m * np.sin(q2)
    return jac


def polar_from_cartesian_jacobian(p_m: FloatArray) -> FloatArray:
    """R = d(l, theta)/d(x, z) at toe position p, shape (..., 2, 2).

    l = |p|, theta = atan2(x, -z):  dl = (x dx + z dz)/l,  dtheta = (-z dx + x dz)/l^2.
    """
    x, z = p_m[..., 0], p_m[..., 1]
    l_sq = x * x + z * z
    length = np.sqrt(l_sq)
    rot = np.empty(p_m.shape[:-1] + (2, 2))
    rot[..., 0, 0] = x / length
    rot[..., 0, 1] = z / length
    rot[..., 1, 0] = -z / l_sq
    rot[..., 1, 1] = x / l_sq
    return rot


def polar_jacobian(geometry: LegGeometry, q_rad: FloatArray) -> FloatArray:
    """J_P = d(l, theta)/dq = R(p) J(q), shape (..., 2, 2). Joint torques are tau = J_P^T f."""
    p = forward_kinematics(geometry, q_rad)
    return polar_from_cartesian_jacobian(p) @ cartesian_jacobian(geometry, q_rad)


def leg_polar(geometry: LegGeometry, q_rad: FloatArray, qd_rad_s: FloatArray) -> LegPolar:
    """Leg length, angle and their rates (p_dot = J_P q_dot) from joint angles and rates."""
    q = np.asarray(q_rad, dtype=float)
    qd = np.asarray(qd_rad_s, dtype=float)
    p = forward_kinematics(geometry, q)
    jac_p = polar_from_cartesian_jacobian(p) @ cartesian_jacobian(geometry, q)
    rates = (jac_p @ qd[..., None])[..., 0]
    return LegPolar(
        length_m=np.hypot(p[..., 0], p[..., 1]),
        angle_rad=np.arctan2(p[..., 0], -p[..., 1]),
        length_rate_m_s=rates[..., 0],
        angle_rate_rad_s=rates[..., 1],
    )


class LegPose(NamedTuple):
    """One sample of the leg in floats: the toe p = (x, z) and its rate in the hip frame, the
    polar leg state, and the polar Jacobian J_P = d(l, theta)/dq by rows."""

    x_m: float
    z_m: float
    x_rate_m_s: float
    z_rate_m_s: float
    polar: LegPolar
    jp_length: tuple[float, float]   # (dl/dq1, dl/dq2) [m/rad]
    jp_angle: tuple[float, float]    # (dtheta/dq1, dtheta/dq2) [rad/rad]


def leg_pose(geometry: LegGeometry, q1_rad: float, q2_rad: float, qd1_rad_s: float, qd2_rad_s: float) -> LegPose:
    """forward_kinematics, cartesian_jacobian, polar_jacobian and leg_polar of one sample in floats
    (the same equations; tests/test_kinematics.py holds them to the arrays' results)."""
    s1, c1, s2, c2 = math.sin(q1_rad), math.cos(q1_rad), math.sin(q2_rad), math.cos(q2_rad)
    l1, l2 = geometry.l1_m, geometry.l2_m
    x, z = l1 * s1 + l2 * s2, -l1 * c1 - l2 * c2
    j11, j12, j21, j22 = l1 * c1, l2 * c2, l1 * s1, l2 * s2          # J = dp/dq (rows x, z)
    xd, zd = j11 * qd1_rad_s + j12 * qd2_rad_s, j21 * qd1_rad_s + j22 * qd2_rad_s
    l_sq = x * x + z * z
    length = math.sqrt(l_sq)
    r11, r12, r21, r22 = x / length, z / length, -z / l_sq, x / l_sq   # R = d(l, theta)/d(x, z)
    jl = (r11 * j11 + r12 * j21, r11 * j12 + r12 * j22)
    ja = (r21 * j11 + r22 * j21, r21 * j12 + r22 * j22)
    polar = LegPolar(length, math.atan2(x, -z), jl[0] * qd1_rad_s + jl[1] * qd2_rad_s,
                     ja[0] * qd1_rad_s + ja[1] * qd2_rad_s)
    return LegPose(x, z, xd, zd, polar, jl, ja)


def check_in_workspace(geometry: LegGeometry, length_m: float, angle_rad: float) -> None:
    """Raise WorkspaceError unless (length, angle) is finite and inside the usable workspace."""
    if not (np.isfinite(length_m) and np.isfinite(angle_rad)):
        raise WorkspaceError(f"leg target must be finite, got length={length_m} m, angle={angle_rad} rad")
    if not geometry.min_length_m <= length_m <= geometry.max_length_m:
        raise WorkspaceError(
            f"leg length {length_m:.4f} m outside the workspace "
            f"[{geometry.min_length_m}, {geometry.max_length_m}] m")
    if abs(angle_rad) > geometry.max_angle_rad:
        raise WorkspaceError(
            f"leg angle {angle_rad:.4f} rad outside the workspace +-{geometry.max_angle_rad} rad")


def inverse_kinematics(geometry: LegGeometry, length_m: FloatArray, angle_rad: FloatArray) -> FloatArray:
    """Joint angles (q1, q2) [rad] for a leg length and angle, the knee-forward branch (q1 > q2).

    Law of cosines for the thigh's angle beta to the leg axis: L2^2 = L1^2 + l^2 - 2 L1 l cos(beta),
    q1 = theta + beta; the shank then points along p - L1 u(q1). Raises WorkspaceError outside the
    usable workspace, so the result is never a singular or unreachable pose.
    """
    length = np.asarray(length_m, dtype=float)
    angle = np.asarray(angle_rad, dtype=float)
    if not (np.all(np.isfinite(length)) and np.all(np.isfinite(angle))):
        raise WorkspaceError("leg target must be finite (got NaN or inf)")
    length, angle = np.broadcast_arrays(length, angle)
    bad = ((length < geometry.min_length_m) | (length > geometry.max_length_m)
           | (np.abs(angle) > geometry.max_angle_rad))
    if np.any(bad):
        first = int(np.flatnonzero(bad.ravel())[0])
        check_in_workspace(geometry, float(length.ravel()[first]), float(angle.ravel()[first]))
    l1, l2 = geometry.l1_m, geometry.l2_m
    beta = np.arccos((l1 * l1 + length * length - l2 * l2) / (2.0 * l1 * length))
    q1 = angle + beta
    toe = length[..., None] * link_direction(angle)
    shank = toe - l1 * link_direction(q1)
    q2 = np.arctan2(shank[..., 0], -shank[..., 1])
    return np.stack((q1, q2), axis=-1)
