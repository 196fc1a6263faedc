"""Leg kinematics: round trips, Jacobians against finite differences, virtual work, workspace."""

import numpy as np
import pytest

from hop_vmc.kinematics import (
    LegGeometry,
    WorkspaceError,
    cartesian_jacobian,
    forward_kinematics,
    inverse_kinematics,
    leg_polar,
    leg_pose,
    polar_jacobian,
)

LENGTHS = [0.22, 0.3, 0.45, 0.5, 0.6, 0.66]
ANGLES = [-0.6, -0.2, 0.0, 0.15, 0.6]


@pytest.mark.parametrize("length", LENGTHS)
@pytest.mark.parametrize("angle", ANGLES)
def test_inverse_then_forward_round_trip(geometry, length, angle):
    q = inverse_kinematics(geometry, length, angle)
    leg = leg_polar(geometry, q, np.zeros(2))
    assert leg.length_m == pytest.approx(length, abs=1e-12)
    assert leg.angle_rad == pytest.approx(angle, abs=1e-12)


def test_forward_then_inverse_round_trip(geometry):
    rng = np.random.default_rng(1)
    lengths = rng.uniform(geometry.min_length_m, geometry.max_length_m, 200)
    angles = rng.uniform(-geometry.max_angle_rad, geometry.max_angle_rad, 200)
    q = inverse_kinematics(geometry, lengths, angles)
    again = inverse_kinematics(geometry, *leg_polar(geometry, q, np.zeros_like(q))[:2])
    np.testing.assert_allclose(again, q, atol=1e-10)


def test_vertical_leg_is_symmetric_for_equal_links(geometry):
    q = inverse_kinematics(geometry, 0.5, 0.0)
    assert q[0] == pytest.approx(-q[1])
    assert q[0] == pytest.approx(np.arccos(0.5 / (2 * geometry.l1_m)))
    np.testing.assert_allclose(forward_kinematics(geometry, q), [0.0, -0.5], atol=1e-12)


def _fd(fun, q, eps=1e-7):
    cols = [(fun(q + eps * e) - fun(q - eps * e)) / (2 * eps) for e in np.eye(2)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("length,angle", [(0.25, 0.1), (0.5, 0.0), (0.63, -0.4)])
def test_jacobians_match_finite_differences(geometry, length, angle):
    q = inverse_kinematics(geometry, length, angle)
    np.testing.assert_allclose(cartesian_jacobian(geometry, q), _fd(lambda x: forward_kinematics(geometry, x), q),
                               atol=1e-7)

    def polar(x):
        leg = leg_polar(geometry, x, np.zeros(2))
        return np.array([leg.length_m, leg.angle_rad])
    np.testing.assert_allclose(polar_jacobian(geometry, q), _fd(polar, q), atol=1e-7)


def test_virtual_work_tau_qdot_equals_f_pdot(geometry):
    """tau = J_P^T f delivers the same power at the joints as f does on the polar coordinates."""
    rng = np.random.default_rng(2)
    q = inverse_kinematics(geometry, rng.uniform(0.25, 0.65, 50), rng.uniform(-0.5, 0.5, 50))
    qd = rng.normal(size=(50, 2))
    f = rng.normal(size=(50, 2)) * [300.0, 20.0]
    jac = polar_jacobian(geometry, q)
    tau = np.einsum("nji,nj->ni", jac, f)
    pdot = np.einsum("nij,nj->ni", jac, qd)
    np.testing.assert_allclose(np.sum(tau * qd, -1), np.sum(f * pdot, -1), rtol=1e-12, atol=1e-9)


def test_polar_jacobian_is_singular_at_full_extension(geometry):
    q = np.array([0.0, 0.0])  # both links straight down: l = l1 + l2
    assert abs(np.linalg.det(polar_jacobian(geometry, q))) < 1e-12
    assert geometry.max_length_m < geometry.l1_m + geometry.l2_m


@pytest.mark.parametrize("length,angle,match", [
    (float("nan"), 0.0, "finite"), (0.3, float("inf"), "finite"), (0.69, 0.0, "outside the workspace"),
    (0.1, 0.0, "outside the workspace"), (0.5, 1.0, "angle"),
])
def test_targets_outside_the_workspace_are_rejected(geometry, length, angle, match):
    with pytest.raises(WorkspaceError, match=match):
        inverse_kinematics(geometry, length, angle)


@pytest.mark.parametrize("kwargs,match", [
    ({"l3_m": 0.3}, "parallelogram"), ({"max_length_m": 0.7}, "max_length_m"),
    ({"l1_m": float("nan")}, "l1_m"), ({"l4_m": 0.4}, "l4_m"),
])
def test_bad_geometry_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LegGeometry(**kwargs)


@pytest.mark.parametrize("length", LENGTHS)
@pytest.mark.parametrize("angle", ANGLES)
def test_one_sample_in_floats_is_the_arrays_kinematics(geometry, length, angle):
    q = inverse_kinematics(geometry, length, angle)
    qd = np.array([1.3, -0.7])
    pose = leg_pose(geometry, float(q[0]), float(q[1]), float(qd[0]), float(qd[1]))
    np.testing.assert_allclose((pose.x_m, pose.z_m), forward_kinematics(geometry, q), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose((pose.x_rate_m_s, pose.z_rate_m_s), cartesian_jacobian(geometry, q) @ qd, rtol=1e-13)
    np.testing.assert_allclose((pose.jp_length, pose.jp_angle), polar_jacobian(geometry, q), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(pose.polar, leg_polar(geometry, q, qd), rtol=1e-12, atol=1e-14)
