"""Plant identification (hop_height/identify.py, hop-identify): known plants recovered from their
hops, the bag-to-overlay tool, and the overlay in the nodes and the tools."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import CONFIG

from hop_height.identify import IdentificationError, identify, model_values


def _hops(plant_params, robot_params, duration_s, sensing=None, ground=None):
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import Sensing, run_closed_loop
    from hop_sim.identify_sim import recording_from_trace
    from hop_vmc.config import RobotModel

    plant, controller = RobotModel.from_parameters(plant_params), RobotModel.from_parameters(robot_params)
    params = planner_params_from_parameters(robot_params, load_height_map())
    trace = run_closed_loop(plant, controller, params, ground or ground_from_parameters(plant_params), duration_s,
                            target_schedule=[(0.0, 0.4), (duration_s / 2, 0.65)], contact=ContactParams(60.0),
                            sensing=sensing or Sensing())
    rec = recording_from_trace(trace)
    return plant, controller, rec, trace


@pytest.fixture(scope="module")
def parameters():
    from hop_vmc.config import config_path, load_parameters
    return load_parameters(config_path("sim.yaml")), load_parameters(config_path("robot.yaml"))


def _errors(result, plant, controller):
    truth = model_values(plant)
    truth["torque_scale"] = plant.actuator.torque_constant_nm_per_a / controller.actuator.torque_constant_nm_per_a
    return {name: result.value(name) / truth[name] - 1.0 for name in truth}


def test_the_mismatched_plant_is_recovered_from_its_hops(parameters):
    """sim.yaml's plant (trunk +10 %, friction +30 %) hopping under the nominal controller, 12 s at
    two targets: every parameter within 3 %, the rail's friction (seen in flight only through the
    trunk's small coupling to the joints) within 4 % (the loop of make identify asks 5 %; -3.0 %
    on the rising rail since the offline loop gives the VMC the planner's target a period later, as
    the ROS graph does)."""
    sim, robot = parameters
    plant, controller, rec, _ = _hops(sim, robot, 12.0)
    result = identify(controller, [rec])
    errors = _errors(result, plant, controller)
    print({k: f"{100 * v:+.2f} %" for k, v in errors.items()})
    assert all(abs(e) < (0.04 if k.startswith("rail_") else 0.03) for k, e in errors.items()), errors
    assert result.alignment == "start"   # closed_loop reports the current it holds over the next interval


@pytest.mark.parametrize("noise_rad_s,rail_tolerance", [(0.01, 0.10), (0.05, 0.25)])
def test_with_sensor_noise_the_motion_parameters_hold(parameters, noise_rad_s, rail_tolerance):
    """Velocity noise and a 19-bit encoder, on a stiff ground: the torque scale, the joint friction
    and the trunk mass within 3 %, the rail friction (seen in flight only through the trunk's small
    coupling to the joints) within 10 % at 0.01 rad/s and 25 % at 0.05, and the standard errors
    reported. They are
    statistical: the remaining errors are systematic (smoothing, the model's structure) and larger
    than them, which the report says."""
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import Sensing

    sim, robot = parameters
    stiff = dataclasses.replace(ground_from_parameters(sim), stiffness_n_per_m=1e6, damping_ns_per_m=950.0)
    plant, controller, rec, _ = _hops(sim, robot, 12.0, Sensing(velocity_noise_rad_s=noise_rad_s,
                                                                counts_per_rev=2 ** 19),
                                      stiff)
    result = identify(controller, [rec])
    errors = _errors(result, plant, controller)
    print({k: f"{100 * v:+.2f} %" for k, v in errors.items()})
    for name in ("torque_scale", "viscous_friction_nms_per_rad", "static_friction_nm", "trunk_kg"):
        assert abs(errors[name]) < 0.03, (name, errors)
    for name in ("rail_up_n", "rail_down_n"):
        assert abs(errors[name]) < rail_tolerance, (name, errors)
    assert all(0.0 < e.std_error < 0.1 * abs(e.value) for e in result.estimates.values())
    # the check that uses none of the fitted equations: the flight times from the liftoff speed
    assert len(result.flight_time_s) >= 8
    assert np.sqrt(np.mean((result.flight_time_predicted_s - result.flight_time_s) ** 2)) < 0.015


@pytest.mark.parametrize("noise_rad_s,stiffness_n_per_m", [(0.0, None), (0.01, None), (0.05, 1e6)])
def test_the_corrected_estimates_hold_within_their_standard_errors(parameters, noise_rad_s, stiffness_n_per_m):
    """Synthetic runs of sim.yaml's plant (19-bit encoder; velocity noise 0, 0.01 and 0.05 rad/s; the
    last on a ground ten times stiffer than the model's): the simulation-corrected estimates within
    3 of their standard errors of the truth, every one, and the standard errors small enough to say
    something (torque scale, joint friction under 1 %; rail and trunk, whose bias depends on the
    ground's unknown stiffness, under 15 %). The raw fit's statistical standard errors do not hold:
    some parameter is more than 3 of them off, which is why the correction exists."""
    from hop_height.identify import corrected_identify
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import Sensing
    from hop_sim.identify_sim import ClosedLoopSimulator, correction_settings
    from hop_vmc.config import config_path, load_parameters

    sim, robot = parameters
    ground = (dataclasses.replace(ground_from_parameters(sim), stiffness_n_per_m=stiffness_n_per_m,
                                  damping_ns_per_m=950.0) if stiffness_n_per_m else None)
    plant, controller, rec, _ = _hops(sim, robot, 12.0, Sensing(velocity_noise_rad_s=noise_rad_s,
                                                                counts_per_rev=2 ** 19, seed=7), ground)
    simulate = ClosedLoopSimulator(robot, load_parameters(config_path("calibration.yaml"), "hop_calibrate"))
    result = corrected_identify(controller, [rec], simulate, correction_settings())
    raw = identify(controller, [rec])
    truth = model_values(plant)
    truth["torque_scale"] = plant.actuator.torque_constant_nm_per_a / controller.actuator.torque_constant_nm_per_a
    z = {k: (e.value - truth[k]) / e.std_error for k, e in result.estimates.items()}
    z_raw = {k: (e.value - truth[k]) / e.std_error for k, e in raw.estimates.items()}
    relative = {k: e.std_error / truth[k] for k, e in result.estimates.items()}
    print({k: f"{100 * (result.value(k) / truth[k] - 1):+.2f} % z {z[k]:+.1f} se {100 * relative[k]:.2f} %" for k in z})
    assert simulate.runs == correction_settings().runs == 10   # 2 iterations x 4 runs, the ground at both ends
    assert all(abs(v) <= 3.0 for v in z.values()), z
    for name in ("torque_scale", "viscous_friction_nms_per_rad", "static_friction_nm"):
        assert relative[name] < 0.01, (name, relative)
    assert all(0.0 < v < 0.15 for v in relative.values()), relative
    assert max(abs(v) for v in z_raw.values()) > 3.0, z_raw
    assert result.uncertainty["viscous_friction_nms_per_rad"].bias < 0.0   # smoothing biases B low (docs)


def test_the_sensor_noise_is_found_from_the_recording(parameters):
    """What the correction simulates: the velocity noise and the encoder's step, from the recording."""
    from hop_height.identify import sensor_noise
    from hop_sim.closed_loop import Sensing

    sim, robot = parameters
    for noise in (0.01, 0.05):
        _, _, rec, _ = _hops(sim, robot, 4.0, Sensing(velocity_noise_rad_s=noise, counts_per_rev=2 ** 19))
        angle, velocity, counts = sensor_noise(rec)
        assert velocity == pytest.approx(noise, rel=0.15)
        assert counts == pytest.approx(2 ** 19, rel=1e-6)
        assert angle < 2e-5
    _, _, rec, _ = _hops(sim, robot, 4.0, Sensing(angle_noise_rad=1e-4))
    angle, _, counts = sensor_noise(rec)
    assert counts == 0.0 and angle == pytest.approx(1e-4, rel=0.25)


def test_the_alignment_of_torque_and_interval_is_found_from_the_data(parameters):
    """A drive that reports the current of the interval that ends at its sample (the effort one
    sample later than closed_loop's): identify keeps that alignment and the same plant."""
    from hop_vmc.actuator import friction_torque_nm

    sim, robot = parameters
    plant, controller, rec, _ = _hops(sim, robot, 8.0)
    motor = rec.effort_nm + friction_torque_nm(controller.actuator, rec.qd_rad_s)   # N C i of the interval after
    later = np.vstack((motor[:1], motor[:-1])) - friction_torque_nm(controller.actuator, rec.qd_rad_s)
    shifted = dataclasses.replace(rec, effort_nm=later, _smooth=None)
    result = identify(controller, [shifted])
    assert result.alignment == "end"
    assert abs(_errors(result, plant, controller)["trunk_kg"]) < 0.03


def test_too_little_data_is_refused(parameters):
    sim, robot = parameters
    plant, controller, rec, _ = _hops(sim, robot, 1.2)
    with pytest.raises(IdentificationError):
        identify(controller, [rec])


def test_hop_identify_writes_an_overlay_that_loads_over_robot_yaml(tmp_path, parameters):
    """The tool (hop-identify, with its correction) on a synthetic bag (0.01 rad/s of velocity noise;
    joint states with effort, phases, hop reports as hop-record writes them): an overlay whose
    values are the corrected identification of what the bag holds, each within 3 of its standard
    errors of sim.yaml's plant and within 3 %, that load_parameters lays over robot.yaml; a report
    with the table beside the truth and the standard error's parts;
    --no-correction writes the raw fit; a bag without phases is refused with exit code 2."""
    from test_leg_view import _write_bag

    from hop_height.identify import corrected_identify, recording_from_bag
    from hop_sim.closed_loop import Sensing
    from hop_sim.identify_sim import ClosedLoopSimulator, correction_settings, main
    from hop_vmc.config import load_parameters

    sim, robot = parameters
    plant, controller, rec, trace = _hops(sim, robot, 12.0, Sensing(velocity_noise_rad_s=0.01, counts_per_rev=2 ** 19,
                                                                    seed=3))
    bag = _write_bag(tmp_path / "hops", trace)
    out = tmp_path / "ident"
    assert main([str(bag), "--out", str(out), "--truth", str(CONFIG / "sim.yaml")]) == 0
    merged = load_parameters(f"{CONFIG / 'robot.yaml'},{out / 'overlay.yaml'}")
    # the overlay is the identification of what the bag holds (its phases are placed by their
    # receive time, so not exactly the in-memory recording's)
    from_bag = recording_from_bag(bag, tuple(str(j) for j in robot["joints"]))
    assert [t for _, t in from_bag.targets] == [r[0] for r in trace.reports]
    simulate = ClosedLoopSimulator(robot, load_parameters(CONFIG / "calibration.yaml", "hop_calibrate"))
    result = corrected_identify(controller, [from_bag], simulate, correction_settings())
    truth = model_values(plant)
    truth["torque_scale"] = plant.actuator.torque_constant_nm_per_a / controller.actuator.torque_constant_nm_per_a
    z = {k: (e.value - truth[k]) / e.std_error for k, e in result.estimates.items()}
    assert all(abs(v) <= 3.0 for v in z.values()), z
    direct = result.overlay_values(controller)
    for key, value in direct.items():
        assert merged[key] == pytest.approx(value, rel=1e-5), key   # the overlay keeps 6 digits
    for key in ("mass.trunk_kg", "rail.friction_n", "actuator.static_friction_nm",
                "actuator.viscous_friction_nms_per_rad"):
        assert merged[key] == pytest.approx(sim[key], rel=0.03), key
    assert merged["leg.l1_m"] == robot["leg.l1_m"]             # the rest is robot.yaml's
    report = (out / "report.md").read_text()
    assert "| trunk_kg |" in report and "true" in report and "last iteration" in report
    assert (out / "residuals.png").exists()
    assert main([str(bag), "--out", str(tmp_path / "raw"), "--no-correction"]) == 0
    raw = load_parameters(tmp_path / "raw" / "overlay.yaml")
    for key, value in identify(controller, [from_bag]).overlay_values(controller).items():
        assert raw[key] == pytest.approx(value, rel=1e-5), key
    bare = _write_bag(tmp_path / "no_phases", trace, phases=False)
    assert main([str(bare), "--out", str(tmp_path / "x")]) == 2


def test_the_overlay_reaches_the_nodes_and_the_tools(tmp_path):
    """robot.yaml,overlay.yaml: the VMC and planner nodes composed (hop-composed) and in processes
    of their own (two --params-file, as ros2 run takes them), hop-calibrate and hop-analyze all
    see the overlay's value."""
    import sys

    import rclpy
    from rclpy.context import Context

    from hop_height.node import PlannerNode
    from hop_vmc.config import load_parameters
    from hop_vmc.node import VmcNode
    from hop_vmc.ros_common import composed_overrides

    overlay = tmp_path / "overlay.yaml"
    overlay.write_text("/**:\n  ros__parameters:\n    mass:\n      trunk_kg: 4.97\n    actuator:\n"
                       "      static_friction_nm: 1.9\n")
    spec = f"{CONFIG / 'robot.yaml'},{overlay}"
    assert load_parameters(spec)["mass.trunk_kg"] == 4.97
    sys.path.insert(0, str(CONFIG.parent / "launch"))
    try:
        from launcher import params_files
    finally:
        sys.path.remove(str(CONFIG.parent / "launch"))
    argv = params_files(spec)
    assert argv == ["--params-file", str(CONFIG / "robot.yaml"), "--params-file", str(overlay)]
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        for cls, name in ((VmcNode, "vmc"), (PlannerNode, "planner")):
            composed = cls(context=ctx, parameter_overrides=composed_overrides(spec, [], name))
            separate = cls(context=ctx, cli_args=["--ros-args", *argv])
            for node in (composed, separate):
                assert node.get_parameter("mass.trunk_kg").value == 4.97
                assert node.get_parameter("actuator.static_friction_nm").value == 1.9
                node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_make_identify_closes_the_loop_from_bag_to_map(tmp_path):
    """launch/identify_loop.py (make identify) end to end through ROS: a recorded bag of the nominal
    controller on sim.yaml's plant, hop-identify, hop-calibrate, and runs with the per-hop
    correction off. The issue's goals: the identified parameters within 5 % of sim.yaml's, the first
    hop after each target change within 2 cm with the identified map (measured 3.6-4.2 mm,
    docs/identification.md), and less than half the nominal map's miss."""
    import json
    import subprocess
    import sys

    from hop_vmc.config import load_parameters

    out = tmp_path / "loop"
    done = subprocess.run([sys.executable, str(CONFIG.parent / "launch/identify_loop.py"), "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    print(done.stdout[-1500:])
    sim = load_parameters(CONFIG / "sim.yaml")
    found = load_parameters(out / "identification/overlay.yaml")
    for key in ("mass.trunk_kg", "rail.friction_n", "actuator.viscous_friction_nms_per_rad",
                "actuator.static_friction_nm", "actuator.torque_constant_nm_per_a"):
        assert found[key] == pytest.approx(sim[key], rel=0.05), key

    def worst(name):
        hops = json.loads((out / f"run_{name}.json").read_text())["hops"]
        errors = []
        for item in "0.5@0,0.3@6,0.7@12,0.4@18,0.6@24".split(","):
            value, at = (float(x) for x in item.split("@"))
            first = next(h for h in hops if h["t_bottom_s"] > at + 1e-9)
            errors.append(abs(first["true_m"] - value))
        return max(errors)

    assert worst("identified") <= 0.02 and worst("identified") < 0.5 * worst("nominal")
