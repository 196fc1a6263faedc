"""The planner's parameters (PlannerParams, from robot.yaml's flat parameters), the flight and
takeoff VMC set points they give, and the targets they accept. Pure Python."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Mapping, NamedTuple

from hop_height.adaptation import ADAPTATIONS, RLS, RlsParams
from hop_height.contact import LinkScaleRule
from hop_height.flight_arc import ComTerms, RailParams
from hop_height.forward import FORWARD, ForwardParams
from hop_height.height_map import HeightMap
from hop_height.liftoff import LiftoffRule
from hop_height.parameters import SPECS
from hop_height.state_machine import MACHINE, StateMachineParams
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.parameters import Binding, value_of
from hop_vmc.vmc import VmcTarget

#: planner.estimator: the summit from the flight time with rail friction up and down (the COM's arc,
#: or the trunk's), or eq. 13's one g'
ESTIMATORS = ("com", "asymmetric", "eq13")


class TargetRejected(ValueError):
    """A target height that the planner will not take."""


#: Each PlannerParams field that is a parameter: its declaration gives the default and the range
PLANNER = Binding({**VMC_SPECS, **SPECS}, {
    "flight_k_n_per_m": ("flight_vmc.k_length_n_per_m", float),
    "flight_c_ns_per_m": ("flight_vmc.c_length_ns_per_m", float),
    "takeoff_length_m": ("takeoff_vmc.leg_length_m", float),
    "takeoff_c_ns_per_m": ("takeoff_vmc.c_length_ns_per_m", float),
    "angle_k_nm_per_rad": ("vmc.angle_stiffness_nm_per_rad", float),
    "angle_c_nms_per_rad": ("vmc.angle_damping_nms_per_rad", float),
    "k_min_n_per_m": ("takeoff_vmc.min_k_n_per_m", float),
    "k_max_n_per_m": ("takeoff_vmc.max_k_n_per_m", float),
    **{f: (f"planner.{f}", float) for f in (
        "min_target_m", "max_target_m", "correction_gain", "max_correction_ratio", "outlier_m", "flight_check_ratio",
        "liftoff_rate_drop_m_s", "liftoff_search_s", "liftoff_level_s", "liftoff_touch_n", "down_summit_m",
        "disturbed_gap_s")},
    **{f: (f"planner.{f}", str) for f in ("estimator", "adaptation")},
    **{f: (f"planner.{f}", int) for f in ("liftoff_fit_samples", "down_hops")},
    "link_scale_identify": ("contact.identify_link_scale", bool),
    "rail_online": ("summit.rail_online", bool),
    "timing_floor_s": ("summit.timing_floor_s", float),
    "chatter_margin_n": ("summit.chatter_margin_n", float),
    **{f"link_scale_{f}": (f"contact.link_scale_{f}", float) for f in (
        "prior_weight_n2", "forgetting", "max", "guard_s", "min_links_force_n")},
})
_d = PLANNER.default


@dataclass(frozen=True)
class PlannerParams:
    """The planner's settings: the defaults and ranges of those that are parameters are their
    declarations' (PLANNER); g_up and g_down come from the robot model's rail friction."""

    machine: StateMachineParams
    height_map: HeightMap
    flight_k_n_per_m: float = _d("flight_k_n_per_m")
    flight_c_ns_per_m: float = _d("flight_c_ns_per_m")
    takeoff_length_m: float = _d("takeoff_length_m")
    takeoff_c_ns_per_m: float = _d("takeoff_c_ns_per_m")
    angle_k_nm_per_rad: float = _d("angle_k_nm_per_rad")
    angle_c_nms_per_rad: float = _d("angle_c_nms_per_rad")
    k_min_n_per_m: float = _d("k_min_n_per_m")
    k_max_n_per_m: float = _d("k_max_n_per_m")
    g_up_m_s2: float = 11.0
    g_down_m_s2: float = 8.6
    estimator: str = _d("estimator")              # "asymmetric" or "eq13" (one g' = g_up)
    min_target_m: float = _d("min_target_m")
    max_target_m: float = _d("max_target_m")
    correction_gain: float = _d("correction_gain")
    max_correction_ratio: float = _d("max_correction_ratio")
    outlier_m: float = _d("outlier_m")
    flight_check_ratio: float = _d("flight_check_ratio")   # flight time vs liftoff speed summit; 0: off
    adaptation: str = _d("adaptation")            # "relative" or "rls" (hop_height/adaptation.py)
    rls: RlsParams = field(default_factory=RlsParams)
    liftoff_rate_drop_m_s: float = _d("liftoff_rate_drop_m_s")
    liftoff_search_s: float = _d("liftoff_search_s")
    liftoff_fit_samples: int = _d("liftoff_fit_samples")
    liftoff_level_s: float = _d("liftoff_level_s")
    liftoff_touch_n: float = _d("liftoff_touch_n")
    link_scale_identify: bool = _d("link_scale_identify")
    link_scale_prior_weight_n2: float = _d("link_scale_prior_weight_n2")
    link_scale_forgetting: float = _d("link_scale_forgetting")
    link_scale_max: float = _d("link_scale_max")
    link_scale_guard_s: float = _d("link_scale_guard_s")
    link_scale_min_links_force_n: float = _d("link_scale_min_links_force_n")
    down_summit_m: float = _d("down_summit_m")    # a summit estimate below this is no hop ...
    down_hops: int = _d("down_hops")              # ... and this many in a row: the leg is down
    disturbed_gap_s: float = _d("disturbed_gap_s")   # a longer joint-state interval: disturbed
    com_terms: ComTerms | None = None             # 'com': the COM below the hip (the robot model's)
    rail: RailParams | None = None                # 'com': the rail's a = f/M, prior and noise
    rail_online: bool = _d("rail_online")         # 'com': a learnt hop by hop (RailFilter)
    timing_floor_s: float = _d("timing_floor_s")
    chatter_margin_n: float = _d("chatter_margin_n")   # a force rising again this much before liftoff: chatter
    forward: ForwardParams | None = None          # forward.enabled: the speed steered (forward.py); None: the rail

    def __post_init__(self) -> None:
        PLANNER.check(self)
        if self.adaptation not in ADAPTATIONS:
            raise ValueError(f"PlannerParams.adaptation must be one of {ADAPTATIONS}, got {self.adaptation!r}")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"PlannerParams.estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if not 0.0 < self.min_target_m < self.max_target_m:
            raise ValueError(f"PlannerParams needs 0 < min_target_m < max_target_m, got "
                             f"{self.min_target_m}, {self.max_target_m}")
        if not 0.0 < self.k_min_n_per_m < self.k_max_n_per_m:
            raise ValueError("PlannerParams needs 0 < k_min_n_per_m < k_max_n_per_m")

    @cached_property
    def flight_gains(self) -> VmcTarget:
        return VmcTarget(self.machine.flight_length_m, 0.0, self.flight_k_n_per_m, self.flight_c_ns_per_m,
                         self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)

    def takeoff_gains(self, k_n_per_m: float) -> VmcTarget:
        return VmcTarget(self.takeoff_length_m, 0.0, k_n_per_m, self.takeoff_c_ns_per_m,
                         self.angle_k_nm_per_rad, self.angle_c_nms_per_rad)

    @cached_property
    def liftoff_rule(self) -> LiftoffRule:
        return LiftoffRule(self.g_up_m_s2, self.liftoff_rate_drop_m_s, self.liftoff_search_s, self.liftoff_fit_samples,
                           self.liftoff_level_s, self.chatter_margin_n, self.liftoff_touch_n)

    @cached_property
    def link_scale_rule(self) -> LinkScaleRule:
        return LinkScaleRule(self.link_scale_prior_weight_n2, self.link_scale_forgetting, self.link_scale_max,
                             self.link_scale_guard_s, self.link_scale_min_links_force_n)


def check_speed_target(params: PlannerParams, target_m_s: float) -> float:
    """The speed target if it is acceptable, else TargetRejected with the reason."""
    if params.forward is None:
        raise TargetRejected("forward speed is not steered here (forward.enabled false: the vertical rail)")
    limit = params.forward.max_speed_m_s
    if not math.isfinite(target_m_s) or abs(target_m_s) > limit:
        raise TargetRejected(f"target speed {target_m_s} m/s outside [-{limit:.2f}, {limit:.2f}] m/s")
    return float(target_m_s)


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
    """PlannerParams from the planner's flat parameters (robot.yaml's; a parameter it does not set
    takes its declared default); the target range is narrowed to what the map can reach."""
    from hop_vmc.config import ConfigError, RobotModel

    model = RobotModel.from_parameters(flat)
    try:
        values = PLANNER.read(flat)
        machine = StateMachineParams(**MACHINE.read(flat))
        height_map = height_map.with_form(str(value_of(flat, "planner.height_map_form", SPECS)))
        lo, hi = reachable_range_m(height_map, values["k_min_n_per_m"], values["k_max_n_per_m"])
        values["min_target_m"] = max(values["min_target_m"], lo)
        values["max_target_m"] = min(values["max_target_m"], hi)
        mass = model.total_mass_kg
        rail = RailParams(model.rail_friction_n / mass,
                          float(value_of(flat, "summit.rail_friction_std_n", SPECS)) / mass,
                          float(value_of(flat, "summit.rail_drift_n", SPECS)) / mass,
                          float(value_of(flat, "summit.liftoff_speed_std_m_s", SPECS)))
        forward = None
        if bool(value_of(flat, "forward.enabled", SPECS)):
            terms = model.mass_terms()
            forward = ForwardParams(**FORWARD.read(flat), mass_kg=terms.total, a1_kg_m=terms.a1, a2_kg_m=terms.a2)
        return PlannerParams(machine=machine, height_map=height_map, g_up_m_s2=model.g_up_m_s2,
                             g_down_m_s2=model.g_down_m_s2, rls=RlsParams(**RLS.read(flat)),
                             com_terms=ComTerms.of(model), rail=rail, forward=forward, **values)
    except KeyError as err:
        raise ConfigError(f"missing parameter {err}") from err
    except ValueError as err:
        raise ConfigError(str(err)) from err
