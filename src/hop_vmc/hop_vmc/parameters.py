"""Parameters, one declaration each: default, range, description with its unit, and whether it may
change live. Each package declares its own (this module: the robot model and the VMC;
hop_height.parameters, hop_driver.parameters, hop_sim.parameters); the nodes' ROS descriptors, the
dataclasses' defaults and ranges, and docs/parameters.md (hop_sim.param_docs) all come from it.
config/*.yaml holds what a robot sets and what differs from a default. Pure data, no ROS.
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable, Iterable, Mapping, NamedTuple


class ParamSpec(NamedTuple):
    default: Any  # its type is the parameter's (a YAML int for a float is accepted)
    description: str  # with the unit in brackets, as "[m]"
    low: float | None = None  # range of a number (inclusive); None for strings, lists, bools
    high: float | None = None
    live: bool = False  # may change while the node runs (validated by the node)

    @property
    def unit(self) -> str:
        """The unit the description gives in brackets ("" when it gives none)."""
        found = re.findall(r"\[([^\]]+)\]", self.description)
        return found[-1] if found else ""


Specs = Mapping[str, ParamSpec]


def defaults(specs: Specs, prefixes: Iterable[str] = ("",)) -> dict[str, Any]:
    """The default of every parameter whose name starts with one of `prefixes`."""
    prefixes = tuple(prefixes)
    return {name: spec.default for name, spec in specs.items() if name.startswith(prefixes)}


def with_defaults(values: Mapping[str, Any], *tables: Specs) -> dict[str, Any]:
    """`values` completed with the default of every parameter of `tables` that they do not set."""
    merged: dict[str, Any] = {}
    for table in tables:
        merged.update(defaults(table))
    merged.update(values)
    return merged


def value_of(values: Mapping[str, Any], name: str, specs: Specs) -> Any:
    """A parameter's value in `values` (flat names), else its declared default."""
    return values[name] if name in values else specs[name].default


def check_range(name: str, value: Any, spec: ParamSpec) -> None:
    """ValueError naming the parameter when a number is not finite or outside its range."""
    if spec.low is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value) or not spec.low <= value <= spec.high:
        raise ValueError(f"{name} must be finite and in [{spec.low:g}, {spec.high:g}], got {value}")


def tuple_of(kind: Callable[[Any], Any]) -> Callable[[Any], tuple[Any, ...]]:
    """A reader of a list parameter as a tuple of `kind`."""
    return lambda values: tuple(kind(v) for v in values)


class Binding:
    """A dataclass's fields bound to their parameters, {field: (parameter, reader)}: the field's
    default is its declaration's, read (`default`); `read` takes every field from a node's flat
    values (the declared default where they lack it); `check` holds each number to its declared
    range. What a class checks beyond that (choices, one field against another) stays its own."""

    def __init__(self, specs: Specs, fields: Mapping[str, tuple[str, Callable[[Any], Any]]]) -> None:
        missing = [name for name, _ in fields.values() if name not in specs]
        if missing:
            raise KeyError(f"no declaration for {missing}")
        self.specs, self.fields = specs, dict(fields)

    def default(self, field: str) -> Any:
        name, reader = self.fields[field]
        return reader(self.specs[name].default)

    def read(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The fields' values from `values` (flat parameter names)."""
        return {field: reader(value_of(values, name, self.specs)) for field, (name, reader) in self.fields.items()}

    def check(self, obj: Any) -> None:
        """ValueError naming the field and its parameter when a number is outside its range."""
        for field, (name, _) in self.fields.items():
            check_range(f"{type(obj).__name__}.{field} ({name})", getattr(obj, field), self.specs[name])


SPECS: dict[str, ParamSpec] = {
    "joints": ParamSpec(
        ["joint1", "joint2"], "joint names, in the order of /hop/current_cmd and of joint1, joint2 of the model"
    ),
    "control_period_s": ParamSpec(0.002, "control period [s] (paper: 2 ms)", 0.0005, 0.02),
    "leg.l1_m": ParamSpec(0.35, "thigh length L1 [m]", 0.05, 2.0),
    "leg.l2_m": ParamSpec(0.35, "shank length L2 [m]", 0.05, 2.0),
    "leg.l3_m": ParamSpec(0.35, "coupler length L3 [m], = L1 for a parallelogram", 0.05, 2.0),
    "leg.l4_m": ParamSpec(0.285, "crank length L4 [m]", 0.01, 2.0),
    "leg.min_length_m": ParamSpec(0.22, "shortest usable leg length [m]", 0.01, 4.0),
    "leg.max_length_m": ParamSpec(0.66, "longest usable leg length [m], below L1 + L2", 0.01, 4.0),
    "leg.max_angle_rad": ParamSpec(0.6, "largest |leg angle| from the vertical accepted in a target [rad]", 0.0, 1.5),
    "mass.trunk_kg": ParamSpec(4.5, "trunk mass at the hip, without the links and the foot [kg]", 0.1, 100.0),
    "mass.foot_kg": ParamSpec(0.05, "foot mass, a point mass at the toe [kg]", 0.0, 10.0),
    "gravity_m_s2": ParamSpec(9.81, "gravity [m/s^2]", 0.1, 30.0),
    "links.thigh_kg": ParamSpec(0.25, "thigh mass [kg]", 0.0, 100.0),
    "links.thigh_com_m": ParamSpec(0.175, "thigh centre of mass, from the hip along the thigh [m]", -2.0, 2.0),
    "links.thigh_inertia_kgm2": ParamSpec(0.00255, "thigh inertia about its centre of mass [kg m^2]", 0.0, 10.0),
    "links.shank_kg": ParamSpec(0.2, "shank mass [kg]", 0.0, 100.0),
    "links.shank_com_m": ParamSpec(
        0.0325, "shank centre of mass, from the knee towards the toe (negative: behind the knee) [m]", -2.0, 2.0
    ),
    "links.shank_inertia_kgm2": ParamSpec(0.00672, "shank inertia about its centre of mass [kg m^2]", 0.0, 10.0),
    "links.crank_kg": ParamSpec(0.1, "crank mass [kg]", 0.0, 100.0),
    "links.crank_com_m": ParamSpec(
        0.1425,
        "crank centre of mass, from the hip along the crank (which points away from the shank's direction) [m]",
        -2.0,
        2.0,
    ),
    "links.crank_inertia_kgm2": ParamSpec(0.000677, "crank inertia about its centre of mass [kg m^2]", 0.0, 10.0),
    "links.coupler_kg": ParamSpec(0.1, "coupler mass [kg]", 0.0, 100.0),
    "links.coupler_com_m": ParamSpec(
        0.175, "coupler centre of mass, from the crank's end along the coupler [m]", -2.0, 2.0
    ),
    "links.coupler_inertia_kgm2": ParamSpec(0.00102, "coupler inertia about its centre of mass [kg m^2]", 0.0, 10.0),
    "rail.friction_n": ParamSpec(6.2, "Coulomb friction of the guide rail [N]", 0.0, 200.0),
    "rail.friction_velocity_eps_m_s": ParamSpec(
        0.01, "velocity scale of the smoothed sign of the rail friction [m/s]", 1e-5, 1.0
    ),
    "actuator.gear_ratio": ParamSpec(31.0, "reduction ratio N", 1.0, 500.0),
    "actuator.torque_constant_nm_per_a": ParamSpec(0.1, "motor torque constant C [N m/A], motor side", 1e-4, 10.0),
    "actuator.max_current_a": ParamSpec(40.0, "current limit [A]", 0.0, 200.0),
    "actuator.rated_current_a": ParamSpec(15.0, "continuous current [A]", 0.0, 200.0),
    "actuator.max_torque_nm": ParamSpec(124.0, "output torque limit [N m]", 0.0, 2000.0),
    "actuator.rotor_inertia_kgm2": ParamSpec(3e-05, "rotor inertia [kg m^2], motor side", 0.0, 1.0),
    "actuator.viscous_friction_nms_per_rad": ParamSpec(0.35, "viscous friction B [N m s/rad], output side", 0.0, 100.0),
    "actuator.static_friction_nm": ParamSpec(1.5, "static friction S [N m], output side", 0.0, 100.0),
    "actuator.friction_velocity_eps_rad_s": ParamSpec(
        0.05, "velocity scale of the smoothed sign of S [rad/s]", 1e-5, 10.0
    ),
    "actuator.static_friction_compensation": ParamSpec(1.0, "fraction of S added to the commanded current", 0.0, 1.0),
    "actuator.viscous_friction_compensation": ParamSpec(
        0.0, "fraction of B q_dot added to the commanded current", 0.0, 1.0
    ),
    "vmc.angle_stiffness_nm_per_rad": ParamSpec(
        100.0, "torsional stiffness keeping the leg vertical [N m/rad]", 0.0, 500.0, True
    ),
    "vmc.angle_damping_nms_per_rad": ParamSpec(4.0, "torsional damping [N m s/rad]", 0.0, 50.0, True),
    "vmc.latency_compensation": ParamSpec(
        True,
        "answer a joint state that came more than a period late for the leg as it will be when the set point acts "
        "(q + q_dot * lead); false: as sampled",
        live=True,
    ),
    "vmc.max_command_lead_s": ParamSpec(0.006, "the most that compensation looks ahead [s]", 0.0, 0.1, True),
    "vmc_limits.max_k_length_n_per_m": ParamSpec(
        5000.0, "largest radial stiffness a VMC target may ask for [N/m]", 0.0, 1e5
    ),
    "vmc_limits.max_c_length_ns_per_m": ParamSpec(
        200.0, "largest radial damping a VMC target may ask for [N s/m]", 0.0, 1e4
    ),
    "vmc_limits.max_k_angle_nm_per_rad": ParamSpec(
        500.0, "largest torsional stiffness in a VMC target [N m/rad]", 0.0, 1e4
    ),
    "vmc_limits.max_c_angle_nms_per_rad": ParamSpec(
        50.0, "largest torsional damping in a VMC target [N m s/rad]", 0.0, 1e3
    ),
    "flight_vmc.leg_length_m": ParamSpec(0.5, "flight VMC rest length [m] (paper: 0.5)", 0.05, 4.0),
    "flight_vmc.k_length_n_per_m": ParamSpec(1000.0, "flight VMC stiffness [N/m] (paper: 1000)", 0.0, 1e5, True),
    "flight_vmc.c_length_ns_per_m": ParamSpec(30.0, "flight VMC damping [N s/m] (paper: 30)", 0.0, 1e4, True),
    "bench.timing_file": ParamSpec(
        "", "write the loop's timing (publish and command times per cycle, .npz) here at exit; empty: off"
    ),
}
