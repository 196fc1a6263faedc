"""End to end: launch/sim.py against the simulator, in lockstep, with the mismatched plant of
config/sim.yaml (10 % more mass, 30 % more friction than the controller assumes)."""

from __future__ import annotations

import json
import math
import re
import signal
import time
from pathlib import Path

import pytest
import yaml

from graph import REPO, Probe, alive, launched

LIMIT_A = 40.0
TOL_M = 0.02
EST_TOL_M = 0.01


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The paper's experiments: 0.5 m on a 0.48 m stool, stool removed, targets 0.3-0.7 m; each
    node in its own process (make demo runs the same composed)."""
    out = tmp_path_factory.mktemp("demo")
    report = out / "report.json"
    args = ["--separate", "--lockstep", "--duration", "33", "--targets", "0.5@0,0.3@9,0.7@15,0.4@21,0.6@27",
            "--grounds", "0.48@0,0@4", "--report", str(report), "--record", str(out / "bags")]
    with launched("sim.py", args, out / "log.txt") as graph:
        code = graph.wait(timeout_s=400)
        log = graph.output()
    assert code == 0, log[-4000:]
    return json.loads(report.read_text()), log


@pytest.fixture(scope="module")
def demo_bag(demo):
    result, log = demo
    match = re.search(r"launcher: recording into (\S+)", log)
    assert match, log[-2000:]
    return Path(match.group(1))


def test_every_target_is_held_within_2_cm_from_the_third_hop(demo):
    result, _ = demo
    checked = 0
    for seg in result["segments"]:
        if seg["hops"] < 3:
            continue
        assert seg["max_error_from_hop3_m"] <= TOL_M, seg
        assert seg["max_true_error_from_hop3_m"] <= TOL_M, seg
        checked += 1
    labels = [s["label"] for s in result["segments"] if s["hops"] >= 3]
    assert checked >= 5 and any("0.30" in lab for lab in labels) and any("0.70" in lab for lab in labels), labels


def test_the_stool_is_removed_without_a_fall_or_a_limit_fault(demo):
    result, _ = demo
    seg = next(s for s in result["segments"] if s["label"] == "ground 0.00 m")
    assert seg["hops"] >= 3 and seg["settled_at_hop"] is not None and seg["settled_at_hop"] <= 3, seg
    diag = result["sim_diagnostics"]
    assert diag["falls"] == "0" and diag["commands_over_limit"] == "0"
    # the truth saw the ground move once, not before the schedule sent it
    (before, after), = result["ground_moves_s"]
    assert 3.9 < before < after < 6.0, result["ground_moves_s"]


def test_summit_estimate_within_1_cm_of_the_true_apex(demo):
    result, _ = demo
    hops = [h for h in result["hops"] if math.isfinite(h["true_m"])]
    assert len(hops) >= 30
    # every hop except the ones whose flight the ground change cut short (meaningless, as in the paper)
    near_change = [h for h in hops if 3.5 < h["t_landing_s"] < 6.0]
    steady = [h for h in hops if h not in near_change]
    worst = max(abs(h["measured_m"] - h["true_m"]) for h in steady)
    assert worst <= EST_TOL_M, worst


def test_no_current_above_the_limit_and_no_nan(demo):
    """The simulator checks every command it applies: none above the limit, none malformed or NaN."""
    result, _ = demo
    diag = result["sim_diagnostics"]
    assert int(diag["steps"]) > 15_000
    assert diag["commands_over_limit"] == "0" and diag["bad_commands"] == "0"
    assert 0.0 < float(diag["max_current_cmd_a"]) <= LIMIT_A + 1e-9


def test_the_bag_holds_every_step_from_the_start(demo, demo_bag):
    """The recorder ran beside the four nodes; the sim waited for it, so the bag starts at t = 0
    and has every 2 ms step and every command, as the simulator counted them."""
    import numpy as np

    from hop_height.bag import open_reader
    result, log = demo
    with open_reader(demo_bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        stamps = np.array(sorted({reader.deserialize(raw, c.msgtype).header.stamp.sec * 10**9
                                  + reader.deserialize(raw, c.msgtype).header.stamp.nanosec
                                  for c, _, raw in reader.messages(connections=conns)}))
    steps = int(result["sim_diagnostics"]["steps"])
    assert stamps[0] == 0 and np.all(np.diff(stamps) == 2_000_000), np.unique(np.diff(stamps))
    assert len(stamps) >= steps   # the diagnostics were read a little before the end
    assert counts["/hop/current_cmd"] >= steps and counts["/hop/hop_report"] >= len(result["hops"])
    assert re.search(r"/joint_states: \d+ messages, 0 missed", log) and " missed" in log


def test_the_bag_shows_the_leg_where_the_simulator_had_it(demo, demo_bag):
    """/hop/leg_markers went into the bag at markers.rate_hz of sim time (the recorder listened from
    the start), and the picture's trunk, estimated from the joint states alone, is where the sim's
    truth had it: within 5 cm, measured from the first ground (the stool) as the picture is."""
    import numpy as np

    from hop_height.bag import open_reader
    from hop_height.report import TRUTH_FIELDS
    from hop_vmc.conversions import command_stamp_ns
    result, _ = demo
    truth_at: dict[int, tuple[float, float]] = {}
    trunk_at: dict[int, float] = {}
    with open_reader(demo_bag) as reader:
        conns = [c for c in reader.connections if c.topic in ("/hop/leg_markers", "/hop/sim/truth")]
        for c, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            if c.topic == "/hop/leg_markers":
                trunk = next(m for m in msg.markers if m.ns == "trunk")
                assert trunk.header.frame_id == "world"
                trunk_at[trunk.header.stamp.sec * 10**9 + trunk.header.stamp.nanosec] = trunk.pose.position.z
            else:
                stamp = command_stamp_ns(msg)
                row = dict(zip(TRUTH_FIELDS, msg.data))
                truth_at[stamp] = (row["trunk_height_m"], row["ground_height_m"])
    steps = int(result["sim_diagnostics"]["steps"])
    from hop_height.node import planner_defaults
    rate_hz = float(planner_defaults()["markers.rate_hz"])
    assert len(trunk_at) >= 0.9 * steps * 0.002 * rate_hz   # markers.rate_hz of sim time
    first_ground = truth_at[min(truth_at)][1]
    errors = [abs(z - (truth_at[t][0] - first_ground)) for t, z in trunk_at.items() if t in truth_at and t > 0.5e9]
    assert len(errors) >= 0.9 * len(trunk_at) - 20
    print(f"the picture's trunk against the truth: median {1000 * np.median(errors):.1f} mm, worst "
          f"{1000 * max(errors):.1f} mm")
    assert max(errors) < 0.05


def test_analysis_of_the_bag_matches_the_live_report_and_the_truth(demo, demo_bag, tmp_path):
    """hop-analyze on the recorded bag: the same hops as the scenario saw live, the true summit from
    the sim's truth, the figures and the report."""
    from hop_height.analyze import analyze
    result, _ = demo
    a = analyze(demo_bag, tmp_path / "analysis")
    live = result["hops"]
    # the recorder stops after the scenario, so it may have seen one hop more
    assert len(live) >= 30 and len(live) <= len(a.rows) <= len(live) + 1
    for row, hop in zip(a.rows, live):
        assert row.measured_m == pytest.approx(hop["measured_m"], abs=1e-12)
        assert row.k_n_per_m == pytest.approx(hop["k_n_per_m"], abs=1e-9)
        if math.isfinite(hop["true_m"]):
            assert row.true_m == pytest.approx(hop["true_m"], abs=1e-12)
    steady = [r for r in a.rows if math.isfinite(r.true_m) and not 3.5 < r.t_landing_s < 6.0]
    assert max(abs(r.measured_m - r.true_m) for r in steady) <= EST_TOL_M
    labels = [s.label for s in a.segments]
    assert "ground 0.00 m" in labels and "target 0.70 m" in labels, labels
    assert set(a.figures) == {"summit.png", "leg.png", "timing.png"} and not a.notes
    assert len(a.timing.latency_ms) >= len(a.rows) * 300
    assert "![" in (tmp_path / "analysis" / "report.md").read_text()


def test_every_phase_is_visited(demo):
    result, _ = demo
    assert set(result["phases_seen"]) == {"flight", "touchdown", "bottom", "takeoff", "liftoff"}


def test_bad_input_is_rejected_and_the_robot_keeps_hopping(tmp_path):
    from std_msgs.msg import Float64, Float64MultiArray

    from hop_vmc.conversions import labelled_to_msg
    from hop_vmc.ros_common import LATCHED_QOS, SETPOINT_QOS
    from hop_vmc.vmc import VMC_TARGET_FIELDS

    report = tmp_path / "report.json"
    args = ["--lockstep", "--duration", "30", "--targets", "0.45@0", "--report", str(report)]
    with launched("sim.py", args, tmp_path / "log.txt") as graph:
        probe = Probe("bad_input")
        node = probe.node
        try:
            target = node.create_publisher(Float64, "/hop/target_height", SETPOINT_QOS)
            vmc = node.create_publisher(Float64MultiArray, "/hop/vmc_target", LATCHED_QOS)
            assert probe.wait_for_liftoffs(3, 60, graph), "the robot must be hopping before the bad input"
            for bad in (math.nan, -0.2, 5.0):
                target.publish(Float64(data=bad))
            bad_vmc = labelled_to_msg(VMC_TARGET_FIELDS, [0.5, 0.0, 1000.0, 30.0, 100.0, 4.0])
            bad_vmc.data = [0.5, 0.0, 1000.0]
            vmc.publish(bad_vmc)
            probe.spin_for(0.5)  # depth 1: let the first bad target be taken before the next
            vmc.publish(labelled_to_msg(VMC_TARGET_FIELDS, [math.nan, 0.0, 1000.0, 30.0, 100.0, 4.0]))
            # (no current commands: the composed sim takes its VMC's by a call, none from outside, as
            # the driver composed; a bad one to the sim apart: test_nodes, test_e2e_robot)
            probe.spin_for(1.0)
        finally:
            probe.close()
        code = graph.wait(timeout_s=300)
        log = graph.output()
    assert code == 0, log[-3000:]
    assert "target height must be finite" in log
    assert "target height -0.200 m outside the reachable range" in log
    assert "target height 5.000 m outside the reachable range" in log
    assert "VMC target rejected" in log and "expected 6 values" in log and "must be finite" in log
    result = json.loads(report.read_text())
    last = result["hops"][-4:]
    assert len(result["hops"]) >= 10
    assert all(h["target_m"] == 0.45 and abs(h["measured_m"] - 0.45) <= TOL_M for h in last), last
    assert result["sim_diagnostics"]["falls"] == "0"


def test_realtime_mode_hops_and_ctrl_c_stops_everything(tmp_path):
    with launched("sim.py", ["--realtime", "--targets", "0.4@0"], tmp_path / "log.txt") as graph:
        probe = Probe("realtime")
        try:
            assert probe.wait_for_liftoffs(3, 60, graph)
        finally:
            probe.close()
        import subprocess
        import sys
        from pathlib import Path
        hop_target = Path(sys.executable).parent / "hop-target"
        sent = subprocess.run([str(hop_target), "0.35"], capture_output=True, text=True, timeout=60)
        assert sent.returncode == 0 and "sent 0.350 m" in sent.stdout, sent.stderr
        assert graph.wait_for("target summit height 0.350 m", 20)
        time.sleep(4.0)
        pids = graph.child_pids()
        assert set(pids) == {"loop", "scenario"}   # composed, the default
        graph.popen.send_signal(signal.SIGINT)
        code = graph.wait(timeout_s=60)
        log = graph.output()
    assert code == 0, log[-3000:]
    assert "shutdown: zero currents published" in log
    assert not any(alive(pid) for pid in pids.values())
    rows = [ln for ln in log.splitlines() if ln.strip()[:1].isdigit() and ("0.400" in ln or "0.350" in ln)]
    assert len(rows) >= 3, log[-3000:]
    # the summary puts the hops under their target: the sim's real-time stamps count from its own
    # start, and the scenario maps its changes onto them through /hop/sim/truth's stamps
    summary = [ln.split() for ln in log.splitlines() if "target 0.40 m" in ln and ln.strip()[:1].isdigit()]
    assert summary and int(summary[-1][4]) >= 3, log[-3000:]


def test_a_node_that_dies_stops_the_launcher_with_an_error(tmp_path):
    bad = tmp_path / "sim.yaml"
    doc = yaml.safe_load((REPO / "config/sim.yaml").read_text())
    doc["/**"]["ros__parameters"]["sim"]["clock_mode"] = "sometimes"
    bad.write_text(yaml.safe_dump(doc))
    # no way out but the death
    with launched("sim.py", ["--separate", "--sim-params", str(bad)], tmp_path / "log.txt") as graph:
        code = graph.wait(timeout_s=120)
        pids = graph.child_pids()
        log = graph.output()
    assert code != 0
    # a clear message, not the ValueError's traceback (the other nodes, stopped while still
    # importing, may print a KeyboardInterrupt traceback of their own)
    assert "[FATAL] cannot start: sim.clock_mode must be one of" in log and "ValueError" not in log
    assert "sim exited with 2; stopping the others" in log
    assert not any(alive(pid) for pid in pids.values())


def test_bad_schedules_are_refused(tmp_path):
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, str(REPO / "launch/sim.py"), "--targets", "0.5@x"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not value@seconds" in proc.stderr
    proc = subprocess.run([sys.executable, str(REPO / "launch/sim.py"), "--speeds", "0.5@1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--speeds needs --planar" in proc.stderr
    from hop_height.target import main as hop_target
    assert hop_target([]) == 2 and hop_target(["--speed", "nan"]) == 2   # nothing, or nothing finite, to send


def test_on_the_boom_the_robot_hops_forward_at_the_commanded_speed(tmp_path):
    """launch/sim.py --planar (sim.planar, forward.enabled) with /hop/target_speed from the scenario:
    in place, then 0.5 m/s. From the 6th hop at 0.5 m/s the measured speed within 0.1 m/s (the
    core's test holds 0.06 on its plant), the height within 2 cm from the 4th; no fall; the bag's
    analysis draws the speed."""
    report = tmp_path / "report.json"
    args = ["--lockstep", "--planar", "--duration", "16", "--targets", "0.45@0", "--speeds", "0@0,0.5@5",
            "--report", str(report), "--record", str(tmp_path / "bags"), "--analyze"]
    with launched("sim.py", args, tmp_path / "log.txt") as graph:
        code = graph.wait(timeout_s=300)
        log = graph.output()
    assert code == 0, log[-3000:]
    result = json.loads(report.read_text())
    fast = [s for s in result["speeds"] if s["speed_target_m_s"] == 0.5]
    hops = [h for h in result["hops"] if h["t_landing_s"] >= fast[0]["t_landing_s"]]
    assert len(fast) >= 10 and result["sim_diagnostics"].get("falls") == "0", log[-3000:]
    assert all(abs(s["speed_measured_m_s"] - 0.5) < 0.1 for s in fast[5:]), fast
    assert all(abs(h["true_m"] - 0.45) < 0.02 for h in hops[3:]), hops
    assert list(tmp_path.glob("bags/*-analysis/speed.png")), log[-2000:]


def test_composed_lockstep_repeats_bit_for_bit_through_dds_and_by_function_calls(tmp_path):
    """Two lockstep runs with the loop's nodes composed in one process give the same hops to the
    last digit: one through DDS (--handoff topics), one with the direct hand-off (the default: the
    sim calls the VMC and the planner, make bench's faster lockstep). (With each node in its own
    process the planner's new VMC target and the next joint state reach the VMC on different
    topics, which DDS does not order, so a gain switch can land a step later: seen up to 7 mm apart
    on a loaded machine. Inputs from outside the loop, targets and ground, take effect in the step
    in which they arrive; so this run has none after the start.)"""
    runs = []
    for i, handoff in enumerate(("topics", "direct")):
        report = tmp_path / f"report{i}.json"
        args = ["--compose", "--handoff", handoff, "--lockstep", "--duration", "8", "--targets", "0.35@0",
                "--report", str(report)]
        with launched("sim.py", args, tmp_path / f"log{i}.txt") as graph:
            assert graph.wait(timeout_s=300) == 0, graph.output()[-3000:]
        result = json.loads(report.read_text())
        assert result["sim_diagnostics"]["lockstep_misses"] == "0", result["sim_diagnostics"]
        runs.append(result["hops"])
    assert len(runs[0]) >= 6
    assert runs[0] == runs[1]


def test_a_lockstep_recording_beside_a_cpu_hog_has_every_step(tmp_path):
    """The recorder joins the lockstep: with a CPU-bound process beside the run (it starved the
    recorder into losing 21 % of the joint states before), every per-step topic has every step."""
    import subprocess
    import sys

    import numpy as np

    from hop_height.bag import open_reader

    hog = subprocess.Popen([sys.executable, "-c", "import time\nend = time.time() + 300\nwhile time.time() < end: "
                                                  "pass"])
    try:
        args = ["--compose", "--lockstep", "--duration", "6", "--targets", "0.45@0", "--record", str(tmp_path / "bags"),
                "--report", str(tmp_path / "report.json")]
        with launched("sim.py", args, tmp_path / "log.txt") as graph:
            code = graph.wait(timeout_s=300)
            log = graph.output()
    finally:
        hog.kill()
        hog.wait()
    assert code == 0, log[-3000:]
    bag = Path(re.search(r"launcher: recording into (\S+)", log).group(1))
    result = json.loads((tmp_path / "report.json").read_text())
    steps = int(result["sim_diagnostics"]["steps"])
    assert result["sim_diagnostics"]["recorder_misses"] == "0", result["sim_diagnostics"]
    with open_reader(bag) as reader:
        per_step = {}
        for c in reader.connections:
            if c.topic in ("/joint_states", "/hop/leg_state", "/hop/planner/tick"):
                stamps = [getattr(m := reader.deserialize(raw, c.msgtype), "header", m).stamp
                          for _, _, raw in reader.messages(connections=[c])]
                per_step[c.topic] = sorted({s.sec * 10**9 + s.nanosec for s in stamps})
            elif c.topic in ("/hop/current_cmd", "/hop/sim/truth"):
                from hop_vmc.conversions import command_stamp_ns
                per_step[c.topic] = sorted({command_stamp_ns(reader.deserialize(raw, c.msgtype))
                                            for _, _, raw in reader.messages(connections=[c])} - {None})
    assert set(per_step) == {"/joint_states", "/hop/leg_state", "/hop/planner/tick", "/hop/current_cmd",
                             "/hop/sim/truth"}
    for topic, stamps in per_step.items():
        stamps = np.array(stamps)
        assert stamps[0] == 0 and np.all(np.diff(stamps) == 2_000_000), (topic, np.unique(np.diff(stamps)))
        assert len(stamps) >= steps, (topic, len(stamps), steps)
    assert not re.search(r": \d+ messages, [1-9]\d* missed", log), log[-2000:]
