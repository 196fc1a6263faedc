"""config/ discovery, parameter files, the calibration tool, and the colcon build of the workspace."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import CONFIG, REPO

from hop_height.height_map import load_height_map
from hop_vmc.config import ConfigError, RobotModel, config_path, find_config_dir, load_parameters


def test_config_is_found_in_the_repository(monkeypatch):
    monkeypatch.delenv("HOP_CONFIG_DIR", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert find_config_dir() == CONFIG


def test_config_dir_can_be_overridden(monkeypatch, tmp_path):
    shutil.copy(CONFIG / "robot.yaml", tmp_path / "robot.yaml")
    monkeypatch.setenv("HOP_CONFIG_DIR", str(tmp_path))
    assert find_config_dir() == tmp_path
    monkeypatch.setenv("HOP_CONFIG_DIR", str(tmp_path / "nowhere"))
    with pytest.raises(ConfigError, match="robot.yaml"):
        find_config_dir()


def test_parameter_files_merge_wildcard_and_node_sections(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    a: {b: 1.0}\n    c: 2.0\nnode:\n  ros__parameters:\n    c: 3.0\n")
    assert load_parameters(path, "node") == {"a.b": 1.0, "c": 3.0}
    assert load_parameters(path) == {"a.b": 1.0, "c": 2.0}
    path.write_text("- just a list\n")
    with pytest.raises(ConfigError, match="parameter file"):
        load_parameters(path)


def test_robot_model_rejects_bad_values(tmp_path):
    flat = load_parameters(CONFIG / "robot.yaml")
    RobotModel.from_parameters(flat)
    with pytest.raises(ConfigError, match="trunk_mass_kg"):
        RobotModel.from_parameters({**flat, "mass.trunk_kg": -1.0})
    with pytest.raises(ConfigError, match="l1_m"):
        RobotModel.from_parameters({**flat, "leg.l1_m": float("nan")})
    with pytest.raises(ConfigError, match="missing"):
        RobotModel.from_parameters({k: v for k, v in flat.items() if k != "gravity_m_s2"})


def test_g_prime_of_the_default_model_is_the_papers(robot_model):
    assert robot_model.g_up_m_s2 == pytest.approx(11.0, abs=0.05)


def test_committed_height_map_is_a_good_fit_in_the_papers_range():
    hm = load_height_map(CONFIG / "height_map.yaml")
    assert hm.form == "grid" and len(hm.heights_m) * len(hm.k_grid_n_per_m) == hm.samples >= 5000
    assert hm.grid_check_max_m < 0.005      # the grid between its nodes
    # eq. 17 on k 800-2500, h_B 0.25-0.36 m (docs/model.md, "Height map"); the paper: 0.9997
    assert hm.r_squared >= 0.996
    # the grid covers the planner's lowest stiffness: no extrapolation in k
    robot = load_parameters(CONFIG / "robot.yaml")
    assert hm.k_grid_n_per_m[0] <= float(robot["takeoff_vmc.min_k_n_per_m"])
    doc = yaml.safe_load((CONFIG / "height_map.yaml").read_text())
    assert doc["provenance"]["simulations"] >= 5000
    lo, hi = doc["provenance"]["paper_domain"]["ours_m"]
    plo, phi = doc["provenance"]["paper_domain"]["paper_map_m"]
    assert abs(lo - plo) < 0.15 and abs(hi - phi) < 0.3  # the same range as the paper's map


def test_calibration_tool_end_to_end_on_a_small_grid(tmp_path, venv_bin):
    out, png = tmp_path / "map.yaml", tmp_path / "map.png"
    proc = subprocess.run(
        [str(venv_bin / "hop-calibrate"), "--k-count", "8", "--h-b-count", "6", "--no-paper-domain",
         "--output", str(out), "--plot", str(png)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "R^2" in proc.stdout and "p5" in proc.stdout
    hm = load_height_map(out)
    assert hm.samples == 48 and hm.r_squared > 0.99
    assert hm.form == "grid" and np.asarray(hm.heights_m).shape == (6, 8)
    assert "grid: interpolation error" in proc.stdout
    assert png.stat().st_size > 10_000
    # the file says where it came from
    doc = yaml.safe_load(out.read_text())
    assert doc["provenance"]["model"]["trunk_mass_kg"] == load_parameters(config_path("robot.yaml"))["mass.trunk_kg"]
    assert doc["provenance"]["model"]["links"]["thigh_kg"] > 0.0   # the rigid-body leg is what is calibrated
    assert doc["provenance"]["grid"]["k_n_per_m"][2] == 8


def test_calibration_tool_reports_a_bad_config(tmp_path, venv_bin):
    bad = tmp_path / "robot.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    leg: {l1_m: -1}\n")
    proc = subprocess.run([str(venv_bin / "hop-calibrate"), "--robot", str(bad)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "hop-calibrate:" in proc.stderr and "Traceback" not in proc.stderr


def test_workspace_builds_with_colcon(tmp_path, venv_bin):
    """As on the robot's PC: colcon build, then the executables and config are in the install tree."""
    env = {**os.environ, "PATH": f"{venv_bin}{os.pathsep}{os.environ['PATH']}"}
    proc = subprocess.run(
        [str(venv_bin / "colcon"), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(REPO / "src"),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
        capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    install = tmp_path / "install"
    for pkg in ("hop_vmc", "hop_height", "hop_sim", "hop_driver"):
        assert (install / pkg / "share/ament_index/resource_index/packages" / pkg).is_file()
        assert (install / pkg / "share" / pkg / "config/robot.yaml").is_file()
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
    assert os.access(install / "hop_sim/lib/hop_sim/hop-calibrate", os.X_OK)
    # from the install tree, config/ comes through the ament index
    site = sorted(install.glob("*/lib/python3*/site-packages"))
    probe = subprocess.run(
        [sys.executable, "-c", "from hop_vmc.config import find_config_dir; print(find_config_dir())"],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
        env={**env, "AMENT_PREFIX_PATH": os.pathsep.join(str(p) for p in install.iterdir() if p.is_dir()),
             "PYTHONPATH": os.pathsep.join(str(p) for p in site), "PYTHONNOUSERSITE": "1"})
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()) == install / "hop_vmc/share/hop_vmc/config"


@pytest.mark.parametrize("name,node", [("robot.yaml", None), ("sim.yaml", None), ("driver.yaml", None),
                                       ("emulated_drives.yaml", None), ("record.yaml", None)])
def test_every_parameter_in_config_is_declared_and_in_its_range(name, node):
    from hop_sim.param_docs import ALL_SPECS

    flat = load_parameters(CONFIG / name, node)
    missing = sorted(set(flat) - set(ALL_SPECS))
    assert not missing, f"{name}: no declaration in hop_*/parameters.py for {missing}"
    for key, value in flat.items():
        spec = ALL_SPECS[key]
        if spec.low is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            assert spec.low <= value <= spec.high, (key, value)


def test_each_parameter_is_declared_once_with_a_default_of_its_type_in_its_range():
    from hop_sim.param_docs import PACKAGES
    from hop_vmc.parameters import check_range

    seen: dict[str, str] = {}
    for package, specs, _ in PACKAGES:
        for name, spec in specs.items():
            assert name not in seen, f"{name} declared by {seen[name]} and {package}"
            seen[name] = package
            assert spec.default is not None and spec.description, name
            if spec.low is not None:   # a number: its default in its range
                assert isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool), name
                assert spec.low <= spec.high, name
                check_range(name, spec.default, spec)


#: A name's unit suffix and the unit its description must give (the longer suffixes first)
UNITS = (("_rad_s_per_m", "rad s/m"),
         ("_nm_per_a", "N m/A"), ("_a_per_rad_s", "A s/rad"), ("_m_s2", "m/s^2"), ("_m_s", "m/s"), ("_rad_s", "rad/s"),
         ("_ns_per_m", "N s/m"), ("_n_per_m", "N/m"),
         ("_nms_per_rad", "N m s/rad"), ("_nm_per_rad", "N m/rad"), ("_kgm2", "kg m^2"), ("_nm", "N m"),
         ("_n2", "N^2"), ("_ms", "ms"), ("_hz", "Hz"), ("_kg", "kg"), ("_rad", "rad"), ("_m", "m"), ("_s", "s"),
         ("_n", "N"), ("_a", "A"))


def test_a_parameter_whose_name_has_a_unit_says_it_in_its_description():
    from hop_sim.param_docs import ALL_SPECS

    for name, spec in ALL_SPECS.items():
        unit = next((unit for suffix, unit in UNITS if name.endswith(suffix)), None)
        if unit is not None:
            assert spec.unit == unit, (name, spec.unit, unit)


def test_a_value_the_file_lacks_takes_its_declared_default_and_a_bad_one_names_its_parameter():
    from hop_height.parameters import SPECS as HEIGHT_SPECS
    from hop_height.planner_params import PlannerParams, planner_params_from_parameters
    from hop_height.state_machine import StateMachineParams
    from hop_vmc.ros_common import node_values

    robot = load_parameters(CONFIG / "robot.yaml")
    assert "planner.down_hops" not in robot   # a tuning constant the file leaves to its declaration
    params = planner_params_from_parameters(robot, load_height_map())
    assert params.down_hops == HEIGHT_SPECS["planner.down_hops"].default == PlannerParams.down_hops
    assert params.machine.liftoff_force_n == robot["state_machine.liftoff_force_n"]   # the file's value wins
    assert StateMachineParams().liftoff_force_n == HEIGHT_SPECS["state_machine.liftoff_force_n"].default
    values = node_values(HEIGHT_SPECS, ("planner.",), robot)
    assert values["planner.down_hops"] == 3 and values["planner.min_target_m"] == robot["planner.min_target_m"]
    assert not any(k.startswith("contact.") for k in values)   # only the prefixes asked for
    with pytest.raises(ConfigError, match=r"link_scale_max \(contact.link_scale_max\)"):
        planner_params_from_parameters({**robot, "contact.link_scale_max": 1e6}, load_height_map())
    with pytest.raises(ValueError, match=r"bottom_dwell_s \(state_machine.bottom_dwell_s\)"):
        StateMachineParams(bottom_dwell_s=-1.0)


def test_the_driver_takes_the_robots_actuator_from_robot_yaml_and_its_drives_from_driver_yaml(tmp_path):
    from hop_driver.node import DriverParams, driver_defaults
    from hop_vmc.ros_common import composed_overrides

    robot, drives = load_parameters(CONFIG / "robot.yaml"), load_parameters(CONFIG / "driver.yaml")
    assert not [k for k in drives if k.startswith("actuator.")]   # one place for the robot's actuator
    values = driver_defaults()
    assert {k: v for k, v in values.items() if k.startswith("actuator.")} == {
        k: v for k, v in robot.items() if k.startswith("actuator.")}
    assert values["drives.node_ids"] == drives["drives.node_ids"]
    # a robot of its own (as launch/robot.py --robot-params and hop-composed hand it): the driver follows
    other = tmp_path / "robot.yaml"
    other.write_text("/**:\n  ros__parameters:\n    actuator: {rated_current_a: 12.0}\n")
    given = {p.name: p.value for p in composed_overrides(f"{CONFIG / 'robot.yaml'},{other},{CONFIG / 'driver.yaml'}",
                                                         [], "driver")}
    params = DriverParams.from_values({**values, **given})
    assert params.config.rated_current_a == 12.0 and params.actuator.rated_current_a == 12.0
