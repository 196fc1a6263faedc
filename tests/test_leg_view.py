"""The leg to look at (hop_height/leg_view.py, leg_markers.py): the linkage's joints, the trunk's
height estimated from joint states and phases against the simulator's truth, and the markers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hop_height.leg_markers import leg_shapes, spring_points
from hop_height.leg_view import (
    LINKS,
    LegMeasures,
    TrunkEstimate,
    TrunkTracker,
    ViewParams,
    hip_above_toe,
    leg_measures,
    leg_measures_at,
    linkage_points,
    track,
)
from hop_vmc.kinematics import cartesian_jacobian, forward_kinematics


def test_the_linkage_closes_as_a_parallelogram(geometry):
    """For random joint angles: the toe is forward_kinematics', the coupler is as long as the thigh
    and parallel to it, the shank's extension behind the knee is the crank's length and parallel."""
    rng = np.random.default_rng(3)
    q = rng.uniform([-0.2, -2.0], [2.0, 0.2], size=(50, 2))
    pts = linkage_points(geometry, q)
    hip, knee, crank_end, coupler_joint, toe = (pts[:, i] for i in range(5))
    np.testing.assert_allclose(toe, forward_kinematics(geometry, q), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(coupler_joint - crank_end, axis=1), geometry.l3_m, atol=1e-12)
    np.testing.assert_allclose(coupler_joint - crank_end, knee - hip, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(knee - coupler_joint, axis=1), geometry.l4_m, atol=1e-12)
    np.testing.assert_allclose(crank_end - hip, coupler_joint - knee, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(toe - knee, axis=1), geometry.l2_m, atol=1e-12)
    assert set(LINKS) == {"thigh", "shank", "crank", "coupler"}


def test_hip_above_toe_is_minus_pz_and_its_rate(geometry):
    q, qd = np.array([0.7, -0.6]), np.array([1.5, -2.0])
    height, rate = hip_above_toe(geometry, q, qd)
    assert height == pytest.approx(-forward_kinematics(geometry, q)[1])
    assert rate == pytest.approx(-(cartesian_jacobian(geometry, q) @ qd)[1])


def _hops(params: ViewParams, ground_schedule, n_hops=6, stance_s=0.12, v0=2.2, leg_m=0.5, dt=0.002):
    """A trunk that hops exactly as the tracker assumes: stance at constant hip height above the
    toe, rising at v0 at liftoff, ballistic with g_up then g_down, landing on the scheduled ground."""
    t, rows = 0.0, []
    hip_world = leg_m + ground_schedule(0.0)
    for _ in range(n_hops):
        ground = ground_schedule(t)
        n = int(stance_s / dt)
        for j in range(n):   # the trunk's speed ramps up to v0 over the last 20 samples (55 m/s^2)
            rows.append((t, leg_m, v0 * max(0.0, 1.0 - (n - 1 - j) / 20), True, leg_m + ground))
            t += dt
        t_lo, hip_lo = rows[-1][0], leg_m + ground
        t_apex = v0 / params.g_up_m_s2
        while True:
            tau = t - t_lo
            hip_world = (hip_lo + v0 * tau - 0.5 * params.g_up_m_s2 * tau ** 2 if tau <= t_apex else
                         hip_lo + 0.5 * v0 * t_apex - 0.5 * params.g_down_m_s2 * (tau - t_apex) ** 2)
            landing_ground = ground_schedule(t)
            if tau > t_apex and hip_world <= landing_ground + leg_m:
                break
            rows.append((t, leg_m, -1.0, False, hip_world))
            t += dt
    return rows


def test_the_tracker_follows_a_ballistic_trunk_and_takes_a_stool_away():
    """On hops that follow its assumptions exactly, the tracker's hip is the true one to within a
    sample's fall, and a ground 0.3 m lower after the third hop is found at the next touchdown."""
    params = ViewParams(g_up_m_s2=11.0, g_down_m_s2=8.6, ground_step_m=0.05)
    ground = lambda t: 0.3 if t < 1.8 else 0.0   # noqa: E731
    rows = _hops(params, ground)
    tracker = TrunkTracker(params)
    errors, grounds = [], []
    for t, height, rate, stance, hip_true in rows:   # links without mass: the trunk is the centre of mass
        est = tracker.update(t, LegMeasures(height, rate, 0.0, 0.0), stance)
        errors.append(abs(est.hip_m - (hip_true - 0.3)))   # the first ground is the picture's 0
        grounds.append((t, est.ground_m, stance))
    assert max(errors) < 0.03   # the landing sample: at most one 2 ms step of a ~3.5 m/s fall
    assert np.median(errors) < 1e-9
    final_stance = [g for t, g, s in grounds if s and t > 2.5]
    assert final_stance and all(abs(g + 0.3) < 0.03 for g in final_stance)
    early_stance = [g for t, g, s in grounds if s and t < 1.0]
    assert all(g == 0.0 for g in early_stance)   # the first ground is the origin of the picture


def _one_flight(tracker: TrunkTracker, t0: float, v0: float, landing_error_m: float) -> TrunkEstimate:
    """Stance, a liftoff at v0, and a touchdown landing_error_m off the ballistic estimate."""
    p = tracker.params
    for j in range(21):   # the speed ramps up to v0 at 50 m/s^2
        tracker.update(t0 + 0.002 * (j - 20), LegMeasures(0.5, v0 * j / 20, 0.0, 0.0), True)
    tracker.update(t0 + 0.004, LegMeasures(0.5, 0.0, 0.0, 0.0), False)
    rise = v0 ** 2 / (2 * p.g_up_m_s2)
    t_land = t0 + v0 / p.g_up_m_s2 + math.sqrt(2 * rise / p.g_down_m_s2)
    return tracker.update(t_land, LegMeasures(0.5 - landing_error_m, 0.0, 0.0, 0.0), True)


def test_the_tracker_keeps_its_ground_and_learns_the_error_of_its_flights():
    """Touchdowns 3 cm off the ballistic estimate (within ground_step_m): the ground stays, the
    error is learnt as a bias; then a stool taken away (0.2 m lower) is found at its true depth."""
    params = ViewParams(ground_step_m=0.05, bias_weight=0.5)
    tracker = TrunkTracker(params)
    for i in range(6):
        est = _one_flight(tracker, i * 1.0, 2.0, -0.03)
        assert est.ground_m == 0.0
    assert tracker.bias_m == pytest.approx(-0.03, abs=1e-3)
    est = _one_flight(tracker, 7.0, 2.0, -0.03 - 0.2)   # the toe meets the ground 0.2 m further down
    assert est.ground_m == pytest.approx(-0.2, abs=2e-3)


def test_the_tracker_ignores_samples_that_are_not_numbers():
    tracker = TrunkTracker(ViewParams())
    tracker.update(0.0, LegMeasures(0.5, 0.0, 0.0, 0.0), True)
    est = tracker.update(0.002, LegMeasures(math.nan, 0.0, 0.0, 0.0), True)
    assert est.hip_m == pytest.approx(0.5)


def test_a_speed_the_trunk_cannot_have_is_not_taken_for_the_liftoff():
    """The planner declaring liftoff a sample late while the leg already extends into the air (a
    stool taken away under the foot): the jump in speed is refused, the sample before is the
    liftoff."""
    tracker = TrunkTracker(ViewParams(max_liftoff_accel_m_s2=200.0))
    tracker.update(0.000, LegMeasures(0.50, 1.80, 0.0, 0.0), True)
    tracker.update(0.002, LegMeasures(0.50, 1.90, 0.0, 0.0), True)
    tracker.update(0.004, LegMeasures(0.51, 3.65, 0.0, 0.0), True)   # +1.75 m/s in 2 ms: the leg, not the trunk
    tracker.update(0.006, LegMeasures(0.52, 5.30, 0.0, 0.0), False)
    assert tracker.t_liftoff_s == 0.002 and tracker.v_liftoff_m_s == 1.90


def test_the_centre_of_mass_below_the_hip_is_the_models(rigid_model):
    """leg_measures' centre of mass against the bodies of config.LinkParams summed by hand, and its
    rate against a finite difference."""
    q, qd = np.array([0.8, -0.7]), np.array([1.2, -0.9])
    m = leg_measures(rigid_model, q, qd)
    t = rigid_model.mass_terms()
    assert m.com_below_hip_m == pytest.approx((t.a1 * math.cos(q[0]) + t.a2 * math.cos(q[1])) / t.total)
    assert tuple(leg_measures_at(rigid_model, q, qd)) == pytest.approx(tuple(float(v) for v in m), rel=1e-12)
    eps = 1e-6
    ahead = leg_measures(rigid_model, q + eps * qd, qd)
    assert m.com_below_hip_rate_m_s == pytest.approx((ahead.com_below_hip_m - m.com_below_hip_m) / eps, rel=1e-4)


def test_on_the_rigid_body_leg_the_estimated_trunk_follows_the_true_one(rigid_model):
    """The whole controller on sim.yaml's plant (heavier, more friction than robot.yaml, which the
    tracker uses), hopping off a 0.2 m stool taken away at 3 s. Live (the markers): the trunk within
    1 cm typically and 5 cm at worst (the first flight, before its error is learnt); the ground at
    every touchdown within 1 cm of the truth. A whole recording (the animation): within 1.5 cm."""
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.leg_view import STANCE_PHASES
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import run_closed_loop
    from hop_vmc.config import RobotModel, config_path, load_parameters

    sim = load_parameters(config_path("sim.yaml"))
    params = planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())
    trace = run_closed_loop(RobotModel.from_parameters(sim), rigid_model, params, ground_from_parameters(sim), 6.0,
                            ground_schedule=[(0.0, 0.2), (3.0, 0.0)], initial_hip_m=0.75, contact=ContactParams(60.0))
    view = ViewParams(params.g_up_m_s2, params.g_down_m_s2, 0.05)
    t = np.array(trace.t_s)
    q, qd = np.array(trace.q_rad), np.array(trace.qd_rad_s)
    stance = np.array([p in STANCE_PHASES for p in trace.phase])
    first = int(np.argmax(stance))   # the picture starts at the first stance; its ground is the picture's 0
    truth_hip = np.array(trace.hip_world_m) - trace.ground_m[first]
    truth_ground = np.array(trace.ground_m) - trace.ground_m[first]
    measures = leg_measures(rigid_model, q, qd)
    tracker = TrunkTracker(view)
    live = np.array([tracker.update(float(t[i]), LegMeasures(*(float(v[i]) for v in measures)), bool(stance[i]))
                     for i in range(len(t))])
    err = np.abs(live[:, 0] - truth_hip)[first:]
    touchdowns = [i for i in range(first + 1, len(t)) if stance[i] and not stance[i - 1]]
    g_err = np.abs(live[touchdowns, 1] - truth_ground[touchdowns])
    hip, _, _ = track(view, rigid_model, t, q, qd, stance)
    batch = np.abs(hip - truth_hip)[first:]
    print(f"trunk estimate live: median {1000 * np.median(err):.1f} mm, worst {1000 * err.max():.1f} mm; "
          f"ground at touchdown worst {1000 * g_err.max():.1f} mm; whole recording worst {1000 * batch.max():.1f} mm")
    assert len(touchdowns) >= 5 and min(truth_ground[touchdowns]) < -0.15   # the stool was taken away
    assert np.median(err) < 0.01 and err.max() < 0.05
    assert g_err.max() < 0.01
    assert batch.max() < 0.015


def test_the_markers_show_every_part_and_the_phase(geometry):
    q = np.array([0.77, -0.77])
    est = TrunkEstimate(hip_m=0.9, ground_m=0.2, stance=False)
    shapes = leg_shapes(geometry, q, est, "takeoff")
    by_ns = {}
    for s in shapes:
        by_ns.setdefault(s.ns, []).append(s)
    assert set(by_ns) == {"rail", "trunk", "ground", "foot", "spring", "phase", "links"}
    assert len(by_ns["links"]) == 4
    assert len({(s.ns, s.id) for s in shapes}) == len(shapes)   # each updated in place
    toe = forward_kinematics(geometry, q) + np.array([0.0, 0.9])
    assert by_ns["foot"][0].position == pytest.approx((toe[0], 0.0, toe[1]))
    spring = by_ns["spring"][0]
    assert spring.points[0] == pytest.approx((0.0, 0.0,
                                              0.9)) and spring.points[-1] == pytest.approx(by_ns["foot"][0].position)
    assert spring.rgba != leg_shapes(geometry, q, est, "flight")[4].rgba   # coloured by phase
    ground = by_ns["ground"][0]
    assert ground.position[2] + 0.5 * ground.scale[2] == pytest.approx(0.2)   # the top is the ground
    assert by_ns["phase"][0].text == "takeoff"
    for s in shapes:
        assert all(math.isfinite(v) for v in s.position + s.scale)


def test_the_spring_zigzags_between_hip_and_toe():
    pts = spring_points(np.array([0.0, 1.0]), np.array([0.0, 0.5]), coils=4, radius_m=0.02)
    assert len(pts) == 9 and pts[0] == (0.0, 0.0, 1.0) and pts[-1] == (0.0, 0.0, 0.5)
    assert max(abs(p[0]) for p in pts) == pytest.approx(0.02)


def _write_bag(bag, trace, phases=True, joint_states=True, flush_period_s=0.5):
    """A bag of a closed_loop.py trace as hop-record writes it: joint states (with the effort), the
    planner's phases when they changed, its hop reports (without joint states: the rest alone),
    flushed to the disk every flush_period_s of the trace (record.flush_period_s)."""
    from hop_height.bag import DurableWriter, typestore
    from hop_height.report import HOP_REPORT_FIELDS

    ts = typestore()
    T = ts.types
    ser = lambda msg, kind: bytes(ts.serialize_cdr(msg, kind))   # noqa: E731
    with DurableWriter(bag, "mcap") as w:
        js = w.add_topic("/joint_states", "sensor_msgs/msg/JointState") if joint_states else None
        phase = w.add_topic("/hop/phase", "std_msgs/msg/String") if phases else None
        report = w.add_topic("/hop/hop_report", "std_msgs/msg/Float64MultiArray")
        last, flushed_s = None, 0.0
        report_at = dict(zip((round(t / 0.002) for t in trace.report_t_s), trace.reports))
        efforts = trace.effort_nm or [np.zeros(2)] * len(trace.t_s)
        for i, (t, q, qd, e, p) in enumerate(zip(trace.t_s, trace.q_rad, trace.qd_rad_s, efforts, trace.phase)):
            ns = 1_000_000_000 + int(round(t * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
            js is not None and w.write(js, ns, ser(T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=["joint1", "joint2"],
                position=np.array(q), velocity=np.array(qd), effort=np.array(e, dtype=float)),
                "sensor_msgs/msg/JointState"))
            if phase is not None and p != last:
                w.write(phase, ns + 1000, ser(T["std_msgs/msg/String"](data=p), "std_msgs/msg/String"))
                last = p
            if i in report_at:
                dims = [T["std_msgs/msg/MultiArrayDimension"](label=n, size=1, stride=1) for n in HOP_REPORT_FIELDS]
                w.write(report, ns + 2000, ser(T["std_msgs/msg/Float64MultiArray"](
                    layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0),
                    data=np.array(report_at[i], dtype=float)), "std_msgs/msg/Float64MultiArray"))
            if t - flushed_s >= flush_period_s:
                w.flush()
                flushed_s = t
    return bag


def _hop_bag(tmp_path, rigid_model, duration_s=3.0):
    """A bag of duration_s of the whole controller hopping (closed_loop.py) on sim.yaml's plant."""
    from hop_height.contact import ContactParams
    from hop_height.height_map import load_height_map
    from hop_height.planner_params import planner_params_from_parameters
    from hop_sim.calibrate import ground_from_parameters
    from hop_sim.closed_loop import run_closed_loop
    from hop_vmc.config import RobotModel, config_path, load_parameters

    sim = load_parameters(config_path("sim.yaml"))
    params = planner_params_from_parameters(load_parameters(config_path("robot.yaml")), load_height_map())
    trace = run_closed_loop(RobotModel.from_parameters(sim), rigid_model, params, ground_from_parameters(sim),
                            duration_s, initial_hip_m=0.75, contact=ContactParams(60.0))
    return _write_bag(tmp_path / "hops", trace), trace


def test_hop_analyze_animates_a_window_of_a_bag(tmp_path, rigid_model):
    """hop-analyze --animate: a GIF of the window at --fps (real time), one frame per 1/fps, showing
    the leg move (frames differ), embedded in report.md; a window outside the bag is refused."""
    from PIL import Image

    from hop_height.analyze import main as analyze_main

    bag, trace = _hop_bag(tmp_path, rigid_model)
    assert len(trace.reports) >= 2
    out = tmp_path / "out"
    assert analyze_main([str(bag), "--out", str(out), "--animate", "--fps", "10", "--window", "0.5,2.5"]) == 0
    gif = out / "leg.gif" if (out / "leg.gif").exists() else None
    if gif is None:   # with ffmpeg on the machine it is an MP4
        assert (out / "leg.mp4").stat().st_size > 0
        return
    with Image.open(gif) as im:
        assert im.n_frames == 21
        frames = []
        for k in (0, 5, 10):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=int))
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:]))
    assert "leg.gif" in (out / "report.md").read_text()
    assert analyze_main([str(bag), "--out", str(out), "--animate", "--window", "50,60"]) == 2


def test_the_markers_survive_a_bag(geometry):
    """/hop/leg_markers as hop-record writes it (the rclpy CDR bytes) reads back with rosbags'
    typestore (what hop-analyze and Foxglove read), every marker intact."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message

    from hop_height.bag import typestore
    from hop_height.node import markers_to_msg
    from hop_height.record import HOP_TOPICS

    assert HOP_TOPICS["/hop/leg_markers"][0] == "visualization_msgs/msg/MarkerArray"
    shapes = leg_shapes(geometry, np.array([0.77, -0.77]), TrunkEstimate(0.8, 0.0, True), "bottom")
    raw = serialize_message(markers_to_msg(shapes, Time(sec=3, nanosec=4)))
    back = typestore().deserialize_cdr(raw, "visualization_msgs/msg/MarkerArray")
    assert [(m.ns, m.id) for m in back.markers] == [(s.ns, s.id) for s in shapes]
    assert all(m.header.frame_id == "world" and m.header.stamp.sec == 3 for m in back.markers)
    spring = next(m for m in back.markers if m.ns == "spring")
    assert len(spring.points) == len(next(s for s in shapes if s.ns == "spring").points)


def test_the_default_window_fits_a_short_run_and_a_bag_without_joint_states():
    """A run of a few hops (hop-analyze --animate once read past the last hop: IndexError) gets
    the last WINDOW_HOPS hops; one without joint states no window, and --animate says why."""
    from types import SimpleNamespace

    from hop_height.analyze import WINDOW_HOPS, animate, default_window

    js = SimpleNamespace(js_t=np.linspace(0.0, 9.0, 10))
    for n in range(WINDOW_HOPS + 2, WINDOW_HOPS + 8):
        rows = [SimpleNamespace(t_landing_s=float(i)) for i in range(n)]
        t0, t1 = default_window(rows, js)
        assert t1 - t0 == pytest.approx(WINDOW_HOPS) and t1 <= n - 1
    assert default_window([SimpleNamespace(t_landing_s=1.0)] * 2, js) == (0.0, 9.0)   # few hops: the whole run
    empty = SimpleNamespace(js_t=np.zeros(0))
    window = default_window([], empty)
    assert all(math.isnan(t) for t in window)
    with pytest.raises(ValueError, match="needs /joint_states"):
        animate(Path("unused"), empty, None, None, window)


def _cut(trace, t_end_s):
    """The trace up to t_end_s: what a recording stopped then holds."""
    from types import SimpleNamespace

    n = sum(1 for t in trace.t_s if t <= t_end_s)
    kept = [i for i, t in enumerate(trace.report_t_s) if t <= t_end_s]
    return SimpleNamespace(t_s=trace.t_s[:n], q_rad=trace.q_rad[:n], qd_rad_s=trace.qd_rad_s[:n],
                           effort_nm=trace.effort_nm[:n], phase=trace.phase[:n],
                           report_t_s=[trace.report_t_s[i] for i in kept], reports=[trace.reports[i] for i in kept])


def test_hop_analyze_takes_short_and_empty_recordings_without_a_traceback(tmp_path, rigid_model, capsys):
    """Bad recordings are normal input (issue 24): a bag cut before the first, second and third hop
    report, one with joint states only, one with reports only, one with no messages at all: each gets
    its report.md and what can be drawn, or a clear message with exit code 2, never a traceback."""
    from hop_height.analyze import main as analyze_main
    from hop_height.bag import DurableWriter

    _, trace = _hop_bag(tmp_path, rigid_model)
    assert len(trace.reports) >= 2
    first, second = trace.report_t_s[0], trace.report_t_s[1]
    cases = {"no hop": _cut(trace, first - 0.01), "one hop": _cut(trace, first + 0.01),
             "two hops": _cut(trace, second + 0.01)}
    for name, cut in cases.items():
        bag = _write_bag(tmp_path / name.replace(" ", "_"), cut)
        out = tmp_path / f"{name.replace(' ', '_')}-out"
        assert analyze_main([str(bag), "--out", str(out), "--animate", "--fps", "5"]) == 0, name
        assert (out / "report.md").exists(), name
    burst = _write_bag(tmp_path / "burst", _cut(trace, 0.01))   # 10 ms: figures, but not one frame at 5 fps
    assert analyze_main([str(burst), "--out", str(tmp_path / "b-out")]) == 0
    capsys.readouterr()
    assert analyze_main([str(burst), "--out", str(tmp_path / "b-out"), "--animate", "--fps", "5"]) == 2
    assert "share less than two frames at 5 fps" in capsys.readouterr().err
    no_reports = _cut(trace, second + 0.01)
    no_reports.reports, no_reports.report_t_s = [], []
    assert analyze_main([str(_write_bag(tmp_path / "joint_states_only", no_reports)), "--out",
                         str(tmp_path / "js-out"), "--animate", "--fps", "5"]) == 0
    bag = _write_bag(tmp_path / "reports_only", _cut(trace, second + 0.01), joint_states=False)
    assert analyze_main([str(bag), "--out", str(tmp_path / "r-out")]) == 0
    assert "no /joint_states in the bag" in (tmp_path / "r-out" / "report.md").read_text()
    capsys.readouterr()
    assert analyze_main([str(bag), "--out", str(tmp_path / "r-out"), "--animate"]) == 2
    assert "needs /joint_states" in capsys.readouterr().err
    empty = tmp_path / "empty"
    with DurableWriter(empty, "mcap") as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    assert analyze_main([str(empty), "--out", str(tmp_path / "e-out")]) == 0
    assert "no joint states" in (tmp_path / "e-out" / "report.md").read_text()


def test_hop_analyze_takes_a_bag_cut_by_a_power_loss_before_and_after_repair(tmp_path, rigid_model, capsys):
    """Five hops recorded, the file cut in the middle of a chunk as a power loss leaves it (no
    summary, a torn record): hop-analyze says what is wrong and how to mend it (exit 2, no
    traceback); `hop-bag repair` keeps what reached the disk and hop-analyze reads that whole."""
    from hop_height.analyze import main as analyze_main
    from hop_height.bag import repair

    bag, trace = _hop_bag(tmp_path, rigid_model, duration_s=5.5)
    assert len(trace.reports) >= 5
    out = tmp_path / "whole-out"
    assert analyze_main([str(bag), "--out", str(out)]) == 0
    whole = (out / "hops.csv").read_text().strip().splitlines()
    assert len(whole) - 1 == len(trace.reports)        # a header and a row per hop
    (path,) = list(bag.glob("*.mcap"))
    data = path.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / path.name).write_bytes(data[:int(len(data) * 0.7)])
    capsys.readouterr()
    code = analyze_main([str(cut), "--out", str(tmp_path / "cut-out")])
    err = capsys.readouterr().err
    assert code == 2 and "hop-analyze:" in err and "Traceback" not in err
    assert "hop-bag repair" in err
    mended = repair(cut).out
    assert analyze_main([str(mended), "--out", str(tmp_path / "mended-out")]) == 0
    rows = (tmp_path / "mended-out" / "hops.csv").read_text().strip().splitlines()
    assert 1 <= len(rows) - 1 < len(trace.reports)       # the hops before the cut, no more
    assert rows[1:] == whole[1:len(rows)]
