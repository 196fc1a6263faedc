"""What hop-commission concludes from what it read (no bus, no ROS): the drives' identity and
limits against driver.yaml and robot.yaml, which drive a hand-turned joint moved and how far
(node ID, polarity, encoder scale), the zero offsets at the reference pose, and the fit of a
joint's step response, J q'' + B q' + S sign(q') + K (q - q0) + c = tau. Each check is PASS,
WARN or FAIL with the fix."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Mapping, Sequence

import numpy as np

from hop_driver.master import DriverConfig
from hop_driver.protocol import Mode

ELMO_VENDOR_ID = 0x0000_009A
CST_BIT = 1 << (Mode.CYCLIC_SYNC_TORQUE - 1)
#: a drive that moved less than this share of the expected counts did not move
MOVED_SHARE = 0.2
#: samples slower than this are left out of the friction fit (static friction's smooth zone) [rad/s]
FIT_MIN_SPEED_RAD_S = 0.2


class Status(str, Enum):
    PASS = "PASS"
    WARN = "WARN"
    FAIL = "FAIL"


@dataclass(frozen=True)
class Check:
    step: str
    status: Status
    what: str
    fix: str = ""


@dataclass(frozen=True)
class DriveInfo:
    """What a drive says about itself (None: it refused or lacks the object)."""

    node_id: int
    vendor_id: int | None = None
    product_code: int | None = None
    revision: int | None = None
    serial: int | None = None
    device_name: str | None = None
    software_version: str | None = None
    supported_modes: int | None = None
    rated_current_ma: int | None = None     # 0x6075
    rated_torque_mnm: int | None = None     # 0x6076, motor side
    max_torque_permille: int | None = None  # 0x6072
    max_current_permille: int | None = None  # 0x6073


@dataclass
class Learnt:
    """The drives as the operator's moves showed them, in joint order."""

    node_ids: list[int]
    polarity: list[int]
    counts_per_rev: list[float]
    zero_offsets_rad: list[float] = field(default_factory=list)

    @property
    def encoder_counts_per_rev(self) -> float:
        """The one drives.encoder_counts_per_rev for both: the mean, whole counts."""
        return float(round(float(np.mean(self.counts_per_rev))))


@dataclass(frozen=True)
class JointFit:
    """A joint's step response: inertia, viscous and static friction, stiffness (all joint side)."""

    inertia_kgm2: float
    viscous_nms_per_rad: float
    static_nm: float
    stiffness_nm_per_rad: float
    r_squared: float
    samples: int


def identity_checks(found: Sequence[int], infos: Mapping[int, DriveInfo], config: DriverConfig,
                    safety_max_current_a: float, tolerance: float) -> list[Check]:
    """The drives on the bus against driver.yaml (node IDs) and robot.yaml (actuator), and their
    limits against the safety layer's."""
    checks = [Check("bus", Status.WARN, f"node {n} is on the bus but not in drives.node_ids {list(config.node_ids)}",
                    "if it is one of the leg's drives, put its ID in drives.node_ids")
              for n in found if n not in config.node_ids]
    for j, node_id in enumerate(config.node_ids):
        if node_id not in found:
            checks.append(Check("bus", Status.FAIL, f"drive {node_id} (joint {j + 1}) does not answer",
                                f"check its power, its node ID setting and the bus termination; IDs found: "
                                f"{sorted(found)} (drives.node_ids)"))
            continue
        checks += _drive_checks(infos[node_id], config, safety_max_current_a, tolerance)
    return checks


def _drive_checks(info: DriveInfo, config: DriverConfig, safety_max_current_a: float,
                  tolerance: float) -> list[Check]:
    n, out = info.node_id, []
    name = f"drive {n}: {info.device_name or '?'}, software {info.software_version or '?'}, serial {info.serial}"
    if info.vendor_id != ELMO_VENDOR_ID:
        out.append(Check("identity", Status.WARN, f"{name}: vendor 0x{info.vendor_id or 0:08X}, not Elmo's",
                         "the driver is tested against Elmo's CiA 402 objects: check docs/driver.md's list"))
    else:
        out.append(Check("identity", Status.PASS, f"{name}, Elmo product 0x{info.product_code or 0:08X}"))
    if info.supported_modes is None or not info.supported_modes & CST_BIT:
        out.append(Check("modes", Status.FAIL, f"drive {n} offers no cyclic synchronous torque (mode 10) in 0x6502 "
                         f"(0x{info.supported_modes or 0:08X}): the driver would fall back to profile torque",
                         "enable CST (mode 10) in the drive's setup or firmware; the 2 ms loop assumes it"))
    rated_a = (info.rated_current_ma or 0) / 1000.0
    if abs(rated_a - config.rated_current_a) > tolerance * config.rated_current_a:
        out.append(Check("ratings", Status.FAIL, f"drive {n}: 0x6075 rated current {rated_a:.3f} A, robot.yaml's "
                         f"actuator.rated_current_a {config.rated_current_a:.3f} A",
                         f"if the drive is right, set actuator.rated_current_a: {rated_a:g}; else write 0x6075 = "
                         f"{round(config.rated_current_a * 1000)} mA with the drive's tool"))
    if rated_a > 0 and info.rated_torque_mnm:
        kt = info.rated_torque_mnm / 1000.0 / rated_a
        if abs(kt - config.torque_constant_nm_per_a) > tolerance * config.torque_constant_nm_per_a:
            out.append(Check("ratings", Status.FAIL, f"drive {n}: 0x6076 / 0x6075 = {kt:.4f} N m/A, robot.yaml's "
                             f"actuator.torque_constant_nm_per_a {config.torque_constant_nm_per_a:.4f}",
                             f"set actuator.torque_constant_nm_per_a: {kt:.4g}, or write 0x6076 = "
                             f"{round(config.torque_constant_nm_per_a * rated_a * 1000)} mN m"))
    out += _limit_checks(info, config, safety_max_current_a)
    return out


def _limit_checks(info: DriveInfo, config: DriverConfig, safety_max_current_a: float) -> list[Check]:
    n, kt = info.node_id, config.torque_constant_nm_per_a
    rated_a = (info.rated_current_ma or 0) / 1000.0 or config.rated_current_a
    rated_nm = (info.rated_torque_mnm or 0) / 1000.0 or kt * rated_a
    by_torque_a = (info.max_torque_permille or 0) / 1000.0 * rated_nm / kt
    by_current_a = (info.max_current_permille or 0) / 1000.0 * rated_a
    limit_a = min(by_torque_a, by_current_a)
    # the per mille values are whole numbers: a limit set to the safety layer's is up to one step below it
    if limit_a + max(rated_nm / kt, rated_a) / 1000.0 >= safety_max_current_a:
        return [Check("limits", Status.PASS, f"drive {n} allows {limit_a:.1f} A (0x6072 {info.max_torque_permille}, "
                      f"0x6073 {info.max_current_permille} per mille), the safety layer {safety_max_current_a:.1f} A")]
    need_torque = math.ceil(safety_max_current_a * kt / rated_nm * 1000.0)
    need_current = math.ceil(safety_max_current_a / rated_a * 1000.0)
    which = "0x6072 (max torque)" if by_torque_a <= by_current_a else "0x6073 (max current)"
    return [Check("limits", Status.FAIL, f"drive {n} clamps the current to {limit_a:.1f} A by {which}, below "
                  f"safety.max_current_a {safety_max_current_a:.1f} A: the hops would be weaker than planned",
                  f"write 0x6072 >= {need_torque} and 0x6073 >= {need_current} per mille, or set "
                  f"safety.max_current_a: {math.floor(limit_a * 10) / 10:g}")]


def move_checks(joint: int, angle_rad: float, delta_counts: Mapping[int, int], config: DriverConfig,
                tolerance: float) -> tuple[list[Check], tuple[int, int, float] | None]:
    """The operator turned joint `joint` by angle_rad: which drive moved, in which direction, by how
    many counts. Returns the checks and (node ID, polarity, counts per motor turn), None if none moved."""
    expected = abs(angle_rad) * config.counts_per_rad
    label = config.joints[joint]
    moved = max(delta_counts, key=lambda k: abs(delta_counts[k]))
    counts = delta_counts[moved]
    if abs(counts) < MOVED_SHARE * expected:
        return [Check("hand", Status.FAIL, f"{label}: no drive's encoder moved (largest: drive {moved}, {counts} "
                      f"counts; {expected:.0f} expected)", "check the encoder cable and 0x6064 on the drive")], None
    out = []
    others = [k for k, v in delta_counts.items() if k != moved and abs(v) > MOVED_SHARE * abs(counts)]
    if others:
        out.append(Check("hand", Status.WARN, f"{label}: drives {others} moved as well", "turn one joint at a time"))
    polarity = 1 if counts * angle_rad > 0 else -1
    per_rev = abs(counts) / abs(angle_rad) * 2.0 * math.pi / config.gear_ratio
    expected_id = config.node_ids[joint]
    if moved != expected_id:
        out.append(Check("hand", Status.FAIL, f"{label} turns drive {moved}; drives.node_ids says {expected_id}: "
                         "the node IDs are swapped or wrong",
                         "set drives.node_ids in joint order (the overlay has it)"))
    if polarity != config.polarity[joint]:
        out.append(Check("hand", Status.FAIL, f"{label}: drive {moved} counts down when the joint turns positive: "
                         f"its polarity is {polarity}, drives.polarity says {config.polarity[joint]}",
                         f"set drives.polarity[{joint}]: {polarity}"))
    if abs(per_rev - config.encoder_counts_per_rev) > tolerance * config.encoder_counts_per_rev:
        out.append(Check("hand", Status.FAIL, f"{label}: {per_rev:.0f} counts per motor turn (gear "
                         f"{config.gear_ratio:g}), drives.encoder_counts_per_rev says "
                         f"{config.encoder_counts_per_rev:.0f}",
                         f"set drives.encoder_counts_per_rev: {per_rev:.0f} (or the gear ratio, if that is wrong)"))
    if not any(c.status is Status.FAIL for c in out):
        out.append(Check("hand", Status.PASS, f"{label}: drive {moved}, polarity {polarity}, {per_rev:.0f} counts "
                         "per motor turn, as configured"))
    return out, (moved, polarity, per_rev)


def offset_checks(pose_rad: Sequence[float], counts: Sequence[int], learnt: Learnt, config: DriverConfig,
                  tolerance_rad: float) -> tuple[list[Check], list[float]]:
    """The zero offsets at the reference pose (the driver's q = polarity counts / counts_per_rad - offset)."""
    out, offsets = [], []
    for j, (q_ref, c) in enumerate(zip(pose_rad, counts)):
        per_rad = learnt.counts_per_rev[j] * config.gear_ratio / (2.0 * math.pi)
        offset = learnt.polarity[j] * c / per_rad - q_ref
        offsets.append(offset)
        label = config.joints[j]
        if abs(offset - config.zero_offsets_rad[j]) > tolerance_rad:
            out.append(Check("zero", Status.FAIL, f"{label} reads {q_ref + offset - config.zero_offsets_rad[j]:+.4f} "
                             f"rad at the reference pose ({q_ref:+.4f}): zero offset {offset:+.4f} rad, "
                             f"drives.zero_offsets_rad says {config.zero_offsets_rad[j]:+.4f}",
                             f"set drives.zero_offsets_rad[{j}]: {offset:.4f} (the overlay has it)"))
        else:
            out.append(Check("zero", Status.PASS, f"{label}: zero offset {offset:+.4f} rad, as configured"))
    return out, offsets


def fit_joint(t_s: np.ndarray, q_rad: np.ndarray, qd_rad_s: np.ndarray, torque_nm: np.ndarray,
              sync: np.ndarray | None = None, max_interval_s: float = math.inf) -> JointFit:
    """Least squares of J q'' + B q' + S sign(q') + K (q - q[0]) + c = tau over the sample intervals
    that move: each sample's torque held until the next (as a drive holds its set point from SYNC to
    SYNC), J q'' the change of rate over the interval, the rest at its middle. With `sync` (each
    sample's SYNC number) only intervals between consecutive SYNCs count, and none longer than
    max_interval_s (a late cycle: the drive's set-point deadline may have zeroed the current in it)."""
    t, q, qd, tau = (np.asarray(a, float) for a in (t_s, q_rad, qd_rad_s, torque_nm))
    dt = np.diff(t)
    keep = (dt > 0.0) & (dt <= max_interval_s)
    if sync is not None:
        keep &= np.diff(np.asarray(sync)) == 1
    qd_mid = 0.5 * (qd[1:] + qd[:-1])
    keep &= np.abs(qd_mid) > FIT_MIN_SPEED_RAD_S
    if keep.sum() < 10:
        return JointFit(*([math.nan] * 5), int(keep.sum()))
    qdd = np.diff(qd) / np.where(dt > 0.0, dt, 1.0)
    q_mid = 0.5 * (q[1:] + q[:-1]) - q[0]
    a = np.stack([qdd, qd_mid, np.sign(qd_mid), q_mid, np.ones_like(q_mid)], -1)[keep]
    b = tau[:-1][keep]
    x, *_ = np.linalg.lstsq(a, b, rcond=None)
    resid = b - a @ x
    r2 = 1.0 - float(resid @ resid) / max(float(((b - b.mean()) ** 2).sum()), 1e-12)
    return JointFit(float(x[0]), float(x[1]), float(x[2]), float(x[3]), r2, int(b.size))
