"""Finding and reading the YAML files in config/. Pure Python, no ROS.

The files are ROS 2 parameter files (`<node or /**>: ros__parameters: {...}`), so the same file
feeds `--ros-args --params-file` and the pure core. Nested keys become dotted parameter names
(`leg.l1_m`), as rclpy names them.

Where config/ is:
1. `$HOP_CONFIG_DIR` if set;
2. `share/<pkg>/config` of an installed package (colcon install tree, or `pip install .` with
   `AMENT_PREFIX_PATH` set), found through the ament index;
3. the repository's `config/`, found by walking up from this file (editable installs, where
   `pip install -e` does not install data_files and the ament index knows nothing).
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import yaml

from hop_vmc.actuator import ActuatorParams
from hop_vmc.kinematics import LegGeometry
from hop_vmc.vmc import VmcLimits

CONFIG_ENV = "HOP_CONFIG_DIR"
MARKER_FILE = "robot.yaml"
PACKAGES = ("hop_vmc", "hop_height", "hop_sim", "hop_driver")


class ConfigError(ValueError):
    """A config file that is missing, malformed or holds a value out of range."""


def _share_config_dir(package: str) -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # the core also runs without any ROS package installed
        return None
    try:
        path = Path(get_package_share_directory(package)) / "config"
    except (PackageNotFoundError, ValueError, LookupError, OSError):  # OSError: no AMENT_PREFIX_PATH
        return None
    return path if (path / MARKER_FILE).is_file() else None


def find_config_dir(package: str = "hop_vmc") -> Path:
    """The directory holding robot.yaml, sim.yaml, height_map.yaml (see module docstring)."""
    env = os.environ.get(CONFIG_ENV)
    if env:
        path = Path(env)
        if not (path / MARKER_FILE).is_file():
            raise ConfigError(f"${CONFIG_ENV}={env} has no {MARKER_FILE}")
        return path
    share = _share_config_dir(package)
    if share is not None:
        return share
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "config"
        if (candidate / MARKER_FILE).is_file():
            return candidate
    raise ConfigError(
        f"cannot find config/{MARKER_FILE}: set ${CONFIG_ENV}, build with colcon, or run from the repository")


def config_path(name: str, package: str = "hop_vmc") -> Path:
    return find_config_dir(package) / name


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'leg': {'l1_m': 0.35}} -> {'leg.l1_m': 0.35}."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


#: Separates a parameter file from the overlays on it: `robot.yaml,overlay.yaml` (later files win,
#: as several --params-file do for a ROS node).
OVERLAY_SEPARATOR = ","


def parameter_files(spec: Path | str) -> list[Path]:
    """The files of `base.yaml,overlay.yaml,...`, in order."""
    parts = [p.strip() for p in str(spec).split(OVERLAY_SEPARATOR)]
    if not all(parts):
        raise ConfigError(f"empty file name in the parameter files {spec!r}")
    return [Path(p) for p in parts]


def load_parameters(path: Path | str, node_name: str | None = None) -> dict[str, Any]:
    """Flat parameters of a ROS 2 parameter file: the `/**` section, overlaid by `node_name`'s.
    `path` may name overlays after the file, `robot.yaml,overlay.yaml`: each file's values replace
    the earlier ones (an overlay from hop-identify carries only what it changes)."""
    files = parameter_files(path)
    if len(files) > 1:
        merged: dict[str, Any] = {}
        for f in files:
            merged.update(load_parameters(f, node_name))
        return merged
    path = files[0]
    try:
        # libyaml's loader where PyYAML has it: the height map's grid takes ~0.5 s in pure Python
        # here, at the start of a run when every process wants the CPU
        document = yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"cannot read parameter file {path}: {err}") from err
    if not isinstance(document, Mapping):
        raise ConfigError(f"{path} is not a ROS 2 parameter file (no top-level mapping)")
    flat: dict[str, Any] = {}
    for section in ("/**", node_name, f"/{node_name}" if node_name else None):
        if section and section in document:
            body = document[section]
            if not isinstance(body, Mapping) or "ros__parameters" not in body:
                raise ConfigError(f"{path}: section {section!r} has no ros__parameters")
            flat.update(flatten(body["ros__parameters"]))
    return flat


def _pick(flat: Mapping[str, Any], prefix: str, cls: type) -> Any:
    """Build dataclass `cls` from the keys `prefix.<field>` present in flat."""
    kwargs = {}
    for name in cls.__dataclass_fields__:
        key = f"{prefix}{name}"
        if key in flat:
            kwargs[name] = float(flat[key])
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"parameters {prefix}*: {err}") from err


@dataclass(frozen=True)
class LinkParams:
    """Masses [kg], centres of mass [m] and inertias about the centre of mass [kg m^2] of the
    parallelogram's links (robot.yaml `links.*`). The thigh hangs from joint1 along u(q1), COM
    `thigh_com_m` from the hip; the shank is parallel to u(q2), its COM `shank_com_m` from the knee
    towards the toe (it reaches l4_m behind the knee, where the coupler holds it, so its COM sits
    near the knee); the crank turns with joint2 and points the other way, -u(q2), its COM
    `crank_com_m` from the hip; the coupler runs from the crank's end parallel to the thigh, its
    COM `coupler_com_m` from the crank's end. The foot (robot.yaml mass.foot_kg) is a point mass at
    the toe. All zero: the massless links of the paper's model."""

    thigh_kg: float = 0.0
    thigh_com_m: float = 0.0
    thigh_inertia_kgm2: float = 0.0
    shank_kg: float = 0.0
    shank_com_m: float = 0.0
    shank_inertia_kgm2: float = 0.0
    crank_kg: float = 0.0
    crank_com_m: float = 0.0
    crank_inertia_kgm2: float = 0.0
    coupler_kg: float = 0.0
    coupler_com_m: float = 0.0
    coupler_inertia_kgm2: float = 0.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ConfigError(f"LinkParams.{name} must be finite, got {value}")
            if (name.endswith("_kg") or name.endswith("_kgm2")) and value < 0.0:
                raise ConfigError(f"LinkParams.{name} must be >= 0, got {value}")

    @property
    def mass_kg(self) -> float:
        return self.thigh_kg + self.shank_kg + self.crank_kg + self.coupler_kg

    def scaled(self, factor: float) -> "LinkParams":
        """The same links with every mass and inertia times factor (the centres of mass kept)."""
        return replace(self, **{name: getattr(self, name) * factor for name in self.__dataclass_fields__
                                if name.endswith("_kg") or name.endswith("_kgm2")})


class MassTerms(NamedTuple):
    """The constants of the leg's mass matrix (dynamics.py). Every body's COM is at
    (0, z) + a1 u(q1) + a2 u(q2); summed over trunk, links and foot:
    total = sum m, a1 = sum m a1, a2 = sum m a2, b11 = sum m a1^2 + I (bodies turning with q1)
    + I_rotor, b22 likewise for q2, b12 = sum m a1 a2."""

    total: float
    a1: float
    a2: float
    b11: float
    b22: float
    b12: float


@dataclass(frozen=True)
class RobotModel:
    """The physical model of the leg on its rail: what the controller believes (robot.yaml),
    or the plant that the simulator integrates (sim.yaml)."""

    geometry: LegGeometry
    actuator: ActuatorParams
    trunk_mass_kg: float
    foot_mass_kg: float
    gravity_m_s2: float
    rail_friction_n: float
    rail_friction_velocity_eps_m_s: float
    control_period_s: float
    links: LinkParams = field(default_factory=LinkParams)

    def __post_init__(self) -> None:
        for name in ("trunk_mass_kg", "gravity_m_s2", "rail_friction_velocity_eps_m_s", "control_period_s"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"RobotModel.{name} must be > 0, got {getattr(self, name)}")
        for name in ("foot_mass_kg", "rail_friction_n"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"RobotModel.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def total_mass_kg(self) -> float:
        """Everything that moves on the rail: trunk, links and foot [kg]."""
        return self.trunk_mass_kg + self.foot_mass_kg + self.links.mass_kg

    def mass_terms(self) -> MassTerms:
        """MassTerms of this robot (see there); computed once per model (the force estimate asks
        for them on every joint state)."""
        return self._mass_terms

    @functools.cached_property
    def _mass_terms(self) -> MassTerms:
        """(a1, a2) per body from the docstring of LinkParams."""
        g, k, m_f = self.geometry, self.links, self.foot_mass_kg
        bodies = ((k.thigh_kg, k.thigh_com_m, 0.0), (k.coupler_kg, k.coupler_com_m, -g.l4_m),
                  (k.crank_kg, 0.0, -k.crank_com_m), (k.shank_kg, g.l1_m, k.shank_com_m), (m_f, g.l1_m, g.l2_m))
        rotor = self.actuator.reflected_inertia_kgm2
        return MassTerms(
            total=self.total_mass_kg,
            a1=sum(m * a1 for m, a1, _ in bodies), a2=sum(m * a2 for m, _, a2 in bodies),
            b11=sum(m * a1 * a1 for m, a1, _ in bodies) + k.thigh_inertia_kgm2 + k.coupler_inertia_kgm2 + rotor,
            b22=sum(m * a2 * a2 for m, _, a2 in bodies) + k.crank_inertia_kgm2 + k.shank_inertia_kgm2 + rotor,
            b12=sum(m * a1 * a2 for m, a1, a2 in bodies))

    @functools.cached_property
    def without_links(self) -> "RobotModel":
        """This robot with massless links (trunk, foot and rotors kept): the force estimate's
        other end of its link scale (hop_height.contact)."""
        return replace(self, links=self.links.scaled(0.0))

    @property
    def g_up_m_s2(self) -> float:
        """Deceleration while rising: g + f_rail / (M + m) (paper eq. 9: g')."""
        return self.gravity_m_s2 + self.rail_friction_n / self.total_mass_kg

    @property
    def g_down_m_s2(self) -> float:
        """Acceleration while falling: g - f_rail / (M + m)."""
        return self.gravity_m_s2 - self.rail_friction_n / self.total_mass_kg

    @classmethod
    def from_parameters(cls, flat: Mapping[str, Any]) -> "RobotModel":
        try:
            return cls(
                geometry=_pick(flat, "leg.", LegGeometry),
                actuator=_pick(flat, "actuator.", ActuatorParams),
                trunk_mass_kg=float(flat["mass.trunk_kg"]),
                foot_mass_kg=float(flat["mass.foot_kg"]),
                gravity_m_s2=float(flat["gravity_m_s2"]),
                rail_friction_n=float(flat["rail.friction_n"]),
                rail_friction_velocity_eps_m_s=float(flat["rail.friction_velocity_eps_m_s"]),
                control_period_s=float(flat["control_period_s"]),
                links=_pick(flat, "links.", LinkParams),
            )
        except KeyError as err:
            raise ConfigError(f"missing parameter {err}") from err


def vmc_limits_from_parameters(flat: Mapping[str, Any]) -> VmcLimits:
    return _pick(flat, "vmc_limits.", VmcLimits)


def load_robot_model(path: Path | str | None = None, node_name: str | None = None) -> RobotModel:
    """The RobotModel in robot.yaml (default) or another parameter file."""
    return RobotModel.from_parameters(load_parameters(path or config_path("robot.yaml"), node_name))
