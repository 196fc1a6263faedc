"""The planner's parameters (PlannerParams, from robot.yaml's flat parameters), the flight and
takeoff VMC set points they give, and the targets they accept. Pure Python."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping, NamedTuple

from hop_height.adaptation import ADAPTATIONS, RlsParams
from hop_height.contact import LinkScaleRule
from hop_height.height_map import HeightMap
from hop_height.liftoff import LiftoffRule
from hop_height.state_machine import StateMachineParams
from hop_vmc.vmc import VmcTarget


class TargetRejected(ValueError):
    """A target height that the planner will not take."""


@dataclass(frozen=True)
class PlannerParams:
    machine: StateMachineParams
    height_map: HeightMap
    flight_k_n_per_m: float = 1000.0
    flight_c_ns_per_m: float = 30.0
    takeoff_length_m: float = 0.6
    takeoff_c_ns_per_m: float = 0.0
    angle_k_nm_per_rad: float = 100.0
    angle_c_nms_per_rad: float = 4.0
    k_min_n_per_m: float = 800.0
    k_max_n_per_m: float = 3000.0
    g_up_m_s2: float = 11.0
    g_down_m_s2: float = 8.6
    estimator: str = "asymmetric"          # or "eq13" (one g' = g_up)
    min_target_m: float = 0.2
    max_target_m: float = 1.0
    correction_gain: float = 0.8
    max_correction_ratio: float = 0.5
    outlier_m: float = 0.15
    flight_check_ratio: float = 0.3        # summit from the flight time vs from the liftoff speed; 0: off
    adaptation: str = "relative"           # or "rls" (hop_height/adaptation.py)
    rls: RlsParams = field(default_factory=RlsParams)
    liftoff_rate_drop_m_s: float = 0.2     # the hip's rate below the ballistic by this: the foot is off
    liftoff_search_s: float = 0.012        # how long after the liftoff decision the drop is looked for
    liftoff_fit_samples: int = 5           # unfiltered force values in the line that says when the force ran out
    link_scale_identify: bool = False      # learn the force estimate's link scale from the flights
    link_scale_prior_weight_n2: float = 1.0e4   # how much the scale's prior (1: robot.yaml's links) weighs [N^2]
    link_scale_forgetting: float = 0.9     # per flight
    link_scale_max: float = 3.0            # the scale is kept in [0, this]
    link_scale_guard_s: float = 0.02       # flight samples this close before the touchdown decision are not used
    link_scale_min_links_force_n: float = 10.0   # flight samples whose links' part is smaller are not used
    down_summit_m: float = 0.05            # a hop whose summit estimate is below this is no hop ...
    down_hops: int = 3                     # ... and this many in a row: the leg is down, the planner stops
    disturbed_gap_s: float = 0.01          # a longer joint-state interval in a hop: disturbed, not learned from

    def __post_init__(self) -> None:
        if self.adaptation not in ADAPTATIONS:
            raise ValueError(f"PlannerParams.adaptation must be one of {ADAPTATIONS}, got {self.adaptation!r}")
        if self.estimator not in ("asymmetric", "eq13"):
            raise ValueError(f"PlannerParams.estimator must be 'asymmetric' or 'eq13', got {self.estimator!r}")
        if not 0.0 <= self.correction_gain <= 1.0:
            raise ValueError(f"PlannerParams.correction_gain must be in [0, 1], got {self.correction_gain}")
        if not 0.0 < self.min_target_m < self.max_target_m:
            raise ValueError(f"PlannerParams needs 0 < min_target_m < max_target_m, got "
                             f"{self.min_target_m}, {self.max_target_m}")
        if not 0.0 < self.k_min_n_per_m < self.k_max_n_per_m:
            raise ValueError("PlannerParams needs 0 < k_min_n_per_m < k_max_n_per_m")
        if not (math.isfinite(self.flight_check_ratio) and self.flight_check_ratio >= 0.0):
            raise ValueError(f"PlannerParams.flight_check_ratio must be finite and >= 0, got {self.flight_check_ratio}")
        if not (math.isfinite(self.liftoff_rate_drop_m_s) and self.liftoff_rate_drop_m_s > 0.0):
            raise ValueError(f"PlannerParams.liftoff_rate_drop_m_s must be finite and > 0, got "
                             f"{self.liftoff_rate_drop_m_s}")
        if not (math.isfinite(self.liftoff_search_s) and self.liftoff_search_s >= 0.0):
            raise ValueError(f"PlannerParams.liftoff_search_s must be finite and >= 0, got {self.liftoff_search_s}")
        if self.liftoff_fit_samples < 2:
            raise ValueError(f"PlannerParams.liftoff_fit_samples must be >= 2, got {self.liftoff_fit_samples}")
        for name in ("link_scale_prior_weight_n2", "link_scale_max", "link_scale_guard_s",
                     "link_scale_min_links_force_n"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f"PlannerParams.{name} must be finite and > 0, got {getattr(self, name)}")
        if not (math.isfinite(self.disturbed_gap_s) and self.disturbed_gap_s > 0.0):
            raise ValueError(f"PlannerParams.disturbed_gap_s must be finite and > 0, got {self.disturbed_gap_s}")
        if not 0.0 < self.link_scale_forgetting <= 1.0:
            raise ValueError(f"PlannerParams.link_scale_forgetting must be in (0, 1], got {self.link_scale_forgetting}")

    @cached_property
    def flight_gains(self) -> VmcTarget:
        return VmcTarget(self.machine.flight_length_m, 0.0, self.flight_k_n_per_m, self.flight_c_ns_per_m,
                         self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)

    def takeoff_gains(self, k_n_per_m: float) -> VmcTarget:
        return VmcTarget(self.takeoff_length_m, 0.0, k_n_per_m, self.takeoff_c_ns_per_m,
                         self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)

    @cached_property
    def liftoff_rule(self) -> LiftoffRule:
        return LiftoffRule(self.g_up_m_s2, self.liftoff_rate_drop_m_s, self.liftoff_search_s, self.liftoff_fit_samples)

    @cached_property
    def link_scale_rule(self) -> LinkScaleRule:
        return LinkScaleRule(self.link_scale_prior_weight_n2, self.link_scale_forgetting, self.link_scale_max,
                             self.link_scale_guard_s, self.link_scale_min_links_force_n)


def check_target(params: PlannerParams, target_m: float) -> float:
    """The target if it is acceptable, else TargetRejected with the reason."""
    if not math.isfinite(target_m):
        raise TargetRejected(f"target height must be finite, got {target_m}")
    if not params.min_target_m <= target_m <= params.max_target_m:
        raise TargetRejected(f"target height {target_m:.3f} m outside the reachable range "
                             f"[{params.min_target_m:.3f}, {params.max_target_m:.3f}] m")
    return float(target_m)


def reachable_range_m(height_map: HeightMap, k_min: float, k_max: float) -> tuple[float, float]:
    """Targets the map reaches from some bottom height of its domain with k in [k_min, k_max]
    (where a given bottom height cannot, the planner clamps k and says so)."""
    lo_hb, hi_hb = height_map.h_b_range_m
    grid = [lo_hb + i * (hi_hb - lo_hb) / 20 for i in range(21)]
    lows = [float(height_map.predict(k_min, h)) for h in grid]
    highs = [float(height_map.predict(k_max, h)) for h in grid]
    return min(lows), max(highs)


class VmcSettings(NamedTuple):
    """The flight and takeoff VMC of robot.yaml, shared by the planner and the calibration."""

    flight_length_m: float
    flight_k_n_per_m: float
    flight_c_ns_per_m: float
    takeoff_length_m: float
    takeoff_c_ns_per_m: float
    angle_k_nm_per_rad: float
    angle_c_nms_per_rad: float
    liftoff_length_m: float


def vmc_settings_from_parameters(flat: Mapping[str, Any]) -> VmcSettings:
    """VmcSettings from robot.yaml's flat parameters (KeyError names a missing one)."""
    return VmcSettings(
        float(flat["flight_vmc.leg_length_m"]), float(flat["flight_vmc.k_length_n_per_m"]),
        float(flat["flight_vmc.c_length_ns_per_m"]), float(flat["takeoff_vmc.leg_length_m"]),
        float(flat["takeoff_vmc.c_length_ns_per_m"]), float(flat["vmc.angle_stiffness_nm_per_rad"]),
        float(flat["vmc.angle_damping_nms_per_rad"]), float(flat["state_machine.liftoff_length_m"]))


def planner_params_from_parameters(flat: Mapping[str, Any], height_map: HeightMap) -> PlannerParams:
    """PlannerParams from robot.yaml's flat parameters; the target range is narrowed to what the
    map can reach."""
    from hop_vmc.config import ConfigError, RobotModel

    model = RobotModel.from_parameters(flat)
    try:
        vmc = vmc_settings_from_parameters(flat)
        machine = StateMachineParams(
            flight_length_m=vmc.flight_length_m,
            **{name: float(flat[f"state_machine.{name}"]) for name in StateMachineParams.__dataclass_fields__
               if f"state_machine.{name}" in flat})
        k_min, k_max = float(flat["takeoff_vmc.min_k_n_per_m"]), float(flat["takeoff_vmc.max_k_n_per_m"])
        height_map = height_map.with_form(str(flat.get("planner.height_map_form", height_map.form)))
        lo, hi = reachable_range_m(height_map, k_min, k_max)
        return PlannerParams(
            machine=machine, height_map=height_map,
            flight_k_n_per_m=vmc.flight_k_n_per_m, flight_c_ns_per_m=vmc.flight_c_ns_per_m,
            takeoff_length_m=vmc.takeoff_length_m, takeoff_c_ns_per_m=vmc.takeoff_c_ns_per_m,
            angle_k_nm_per_rad=vmc.angle_k_nm_per_rad, angle_c_nms_per_rad=vmc.angle_c_nms_per_rad,
            k_min_n_per_m=k_min, k_max_n_per_m=k_max,
            g_up_m_s2=model.g_up_m_s2, g_down_m_s2=model.g_down_m_s2,
            estimator=str(flat.get("planner.estimator", "asymmetric")),
            min_target_m=max(float(flat["planner.min_target_m"]), lo),
            max_target_m=min(float(flat["planner.max_target_m"]), hi),
            correction_gain=float(flat["planner.correction_gain"]),
            max_correction_ratio=float(flat["planner.max_correction_ratio"]),
            outlier_m=float(flat["planner.outlier_m"]),
            flight_check_ratio=float(flat.get("planner.flight_check_ratio", PlannerParams.flight_check_ratio)),
            adaptation=str(flat.get("planner.adaptation", PlannerParams.adaptation)),
            link_scale_identify=bool(flat.get("contact.identify_link_scale", PlannerParams.link_scale_identify)),
            down_summit_m=float(flat.get("planner.down_summit_m", PlannerParams.down_summit_m)),
            down_hops=int(flat.get("planner.down_hops", PlannerParams.down_hops)),
            disturbed_gap_s=float(flat.get("planner.disturbed_gap_s", PlannerParams.disturbed_gap_s)),
            link_scale_prior_weight_n2=float(flat.get("contact.link_scale_prior_weight_n2",
                                                      PlannerParams.link_scale_prior_weight_n2)),
            link_scale_forgetting=float(flat.get("contact.link_scale_forgetting", PlannerParams.link_scale_forgetting)),
            link_scale_max=float(flat.get("contact.link_scale_max", PlannerParams.link_scale_max)),
            link_scale_guard_s=float(flat.get("contact.link_scale_guard_s", PlannerParams.link_scale_guard_s)),
            link_scale_min_links_force_n=float(flat.get("contact.link_scale_min_links_force_n",
                                                        PlannerParams.link_scale_min_links_force_n)),
            liftoff_rate_drop_m_s=float(flat.get("planner.liftoff_rate_drop_m_s", PlannerParams.liftoff_rate_drop_m_s)),
            liftoff_search_s=float(flat.get("planner.liftoff_search_s", PlannerParams.liftoff_search_s)),
            liftoff_fit_samples=int(flat.get("planner.liftoff_fit_samples", PlannerParams.liftoff_fit_samples)),
            # planner.rls_<field> in robot.yaml; a missing one keeps RlsParams' default
            rls=RlsParams(**{name: float(flat[f"planner.rls_{name}"]) for name in RlsParams.__dataclass_fields__
                             if f"planner.rls_{name}" in flat}))
    except KeyError as err:
        raise ConfigError(f"missing parameter {err}") from err
    except ValueError as err:
        raise ConfigError(str(err)) from err
