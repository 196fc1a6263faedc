"""End to end, in real time: launch/robot.py --emulate (driver on two emulated drives, VMC, planner).

The robot path's acceptance tests, run by `make realtime`, not by `make test`: the leg moves on the
wall clock and the drives keep the shipped deadlines (100 ms heartbeat, 20 ms set point), so
whether a run passes depends on how the machine schedules the loop, not only on the code (the
same commit passed 2 runs of 3 here and, twenty minutes later on the same idle machine, 0 of 5).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys

import can
import numpy as np
import pytest
import yaml
from conftest import CONFIG

from hop_driver.canlog import summary_lines
from hop_height.report import hop_rows
from hop_sim.drives_process import landings_from_log

from graph import Probe, alive, launched

TARGET_M = 0.45
HOPS = 14
SETTLED = 5   # hops the adaptation takes to learn the plant (judged to 2 cm from the 6th)
OFFSETS_RAD = [0.3, -0.45]   # a robot's zero offsets: every real encoder has some


def driver_params(tmp_path, **drives) -> str:
    """driver.yaml with the robot's zero offsets and the given drives.* values."""
    doc = yaml.safe_load((CONFIG / "driver.yaml").read_text())
    doc["/**"]["ros__parameters"]["drives"].update({"zero_offsets_rad": OFFSETS_RAD, **drives})
    params = tmp_path / "driver.yaml"
    params.write_text(yaml.safe_dump(doc))
    return str(params)


def own_domain() -> tuple[int, dict[str, str]]:
    """A ROS domain of these tests' own and the environment that puts a graph on it, away from the
    DDS participants that the in-process node tests leave in pytest's process on the session's
    domain (47 threads there after test_driver_node.py). With those tests before it in one pytest
    process, a robot graph on the session's domain stalled its loop past the drives' 100 ms
    heartbeat check at its start, and ran on a domain of its own; in the whole suite it stalled on
    its own domain too, so make realtime runs this file in a pytest process of its own as well."""
    domain = 101 + int(os.environ.get("ROS_DOMAIN_ID", "0")) % 100
    return domain, dict(os.environ, ROS_DOMAIN_ID=str(domain))


def rises_m(log: str) -> list[float]:
    """The true rise of each hop, as the emulated drives' process prints it."""
    return [rise for _, rise in landings_from_log(log)]


MATCH_S = 0.03   # a report and the leg's landing this close are the same hop


def judged_hops(log: str, report: dict) -> list[tuple[float, bool]]:
    """(true rise, disturbed) of each reported hop, matched to the leg's landing of the same time
    (the drives' clock is the bus's, as the joint states' stamps); NaN where no landing is near."""
    return [(row.true_m, row.disturbed) for row in hop_rows(report["hops"], landings_from_log(log), MATCH_S)]


def _real_time_allowed() -> bool:
    """Whether a process of ours may take SCHED_FIFO (root, CAP_SYS_NICE or an rtprio limit)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


@pytest.mark.parametrize("rt_priority", [0, 50], ids=["normal-priority", "rt-priority-50"])
def test_the_robot_stack_hops_to_the_commanded_height_through_the_can_path(tmp_path, rt_priority):
    """launch/robot.py --emulate --record: driver, VMC and planner as on the robot, the drives and
    the leg (the simulator's rigid-body dynamics) in a process of their own behind the hop_unix CAN
    bus, the leg on the wall clock, the robot's zero offsets on the encoders, the shipped timeouts
    (driver.yaml as it is but for the offsets), a bag recorded beside it; at normal priority and
    at the README's --rt-priority 50 (where the kernel's RT throttling must not stall the loop past
    the drives' 100 ms heartbeat check; skipped where this user may not take SCHED_FIFO). The leg
    must hop at the commanded height, seen from its own physics: none beyond 6 cm from the 3rd
    hop, every hop from the 6th within 2 cm but those the planner flagged as disturbed (a late
    cycle on a busy machine), every landing where the planner says, no fall, no fault."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hop_vmc.ros_common import DIAGNOSTICS_QOS

    if rt_priority and not _real_time_allowed():
        pytest.skip("SCHED_FIFO not allowed here (needs root, CAP_SYS_NICE or an rtprio limit)")
    # the duration is only an upper bound: the test ends the graph with Ctrl-C once it has seen
    # enough, however long a loaded machine takes to start the processes
    params = driver_params(tmp_path)
    priority = ["--rt-priority", str(rt_priority)] if rt_priority else []
    report_path = tmp_path / "report.json"
    domain, env = own_domain()
    with launched("robot.py", ["--emulate", "--targets", f"{TARGET_M}@0", "--duration", "300", "--driver-params",
                               params, "--report", str(report_path), "--record", str(tmp_path / "bags"), *priority],
                  tmp_path / "log.txt", env) as graph:
        probe = Probe("hops", domain)
        driver: dict[str, str] = {}
        probe.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: [driver.update({kv.key: kv.value for kv in s.values}) for s in m.status
                       if s.name.endswith("hop_driver")],
            DIAGNOSTICS_QOS)
        try:
            assert probe.spin_until(lambda: len(rises_m(graph.output())) >= HOPS or "fall:" in graph.output()
                                    or graph.popen.poll() is not None, 240, graph), graph.output()[-3000:]
            assert probe.spin_until(lambda: "drive_states" in driver, 30, graph), graph.output()[-3000:]
        finally:
            probe.close()
        pids = graph.child_pids()
        running = graph.output()   # what happened while the robot ran (at the stop the drives let the leg fall)
        graph.popen.send_signal(signal.SIGINT)
        code = graph.wait(timeout_s=120)
        log = graph.output()
    assert code == 0, log[-3000:]
    assert not rt_priority or "SCHED_FIFO priority" in log, log[-3000:]
    assert "fall:" not in running and "fault latched" not in running, running[-3000:]
    hops = judged_hops(log, json.loads(report_path.read_text()))
    assert len(hops) >= HOPS - 2 and all(math.isfinite(r) for r, _ in hops), (hops, log[-3000:])
    rises = np.array([r for r, _ in hops[2:]])
    calm = np.array([r for r, disturbed in hops[SETTLED:] if not disturbed])
    print(f"robot path: true rises from hop 3 {np.round(rises, 3).tolist()}, "
          f"{sum(d for _, d in hops[2:])} disturbed")
    # from the 3rd hop none beyond 6 cm; once the map's adaptation has learnt this plant (+10 % mass,
    # +30 % friction: the first hops land 8 cm low and the 3rd can overshoot by 3 cm) every hop that
    # was not disturbed within 2 cm. make stalls measures the goal (from the 3rd hop, four targets)
    assert len(calm) >= (len(hops) - SETTLED) // 2, hops
    assert np.abs(calm - TARGET_M).max() < 0.02 and np.abs(rises - TARGET_M).max() < 0.06, hops
    assert driver["fault"] == "" and "operation enabled" in driver["drive_states"], driver
    assert "drives disabled, bus closed" in log
    bags = [p for p in (tmp_path / "bags").glob("hop_*") if p.is_dir()]
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").exists(), log[-2000:]
    # the CAN log beside the bag: every frame the drives' bus carried (the last few, sent while
    # both stop, may be missing), with the drives' states in it
    carried = int(re.search(r"hop-emulated-drives: (\d+) frames on the bus", log).group(1))
    can_log = bags[0].with_name(bags[0].name + "_can.log")
    logged = sum(1 for _ in can_log.open())
    assert carried - 20 <= logged <= carried, (logged, carried)
    assert any("operation enabled" in line for line in summary_lines(can.LogReader(str(can_log))))
    assert not any(alive(pid) for pid in pids.values())
    assert "drives" in pids and len(pids) >= 4   # the drives in a process of their own, the recorder


ZEROED = re.compile(r"drive (\d): no set point for ([\d.]+) ms: EMCY 0x8250, zero current \(was ([-\d.]+) A\)")


def test_kill_9_of_the_loops_process_in_a_takeoff_leaves_zero_current_within_25_ms(tmp_path):
    """kill -9 of the driver's and VMC's process while the leg thrusts: nobody sends a set point
    any more, and the drives, by their own clock (0x1400:5 = drives.rpdo_timeout_ms, as shipped),
    hold zero current within 25 ms of the last one; the trunk is not thrown (no rise of a metre).
    The launcher sees its node die, stops the rest and exits non-zero."""
    domain, env = own_domain()
    with launched("robot.py", ["--emulate", "--targets", f"{TARGET_M}@0", "--duration", "300", "--driver-params",
                               driver_params(tmp_path)], tmp_path / "log.txt", env) as graph:
        probe = Probe("kill", domain)
        try:
            assert probe.spin_until(lambda: len(rises_m(graph.output())) >= 3, 240, graph), graph.output()[-3000:]
            probe.phases.clear()
            assert probe.spin_until(lambda: "takeoff" in probe.phases, 30, graph), graph.output()[-3000:]
            pids = graph.child_pids()
            before = len(graph.output())
            os.kill(pids["loop"], signal.SIGKILL)
        finally:
            probe.close()
        code = graph.wait(timeout_s=120)
        after = graph.output()[before:]
    assert code != 0 and "loop exited with -9" in after, after[-3000:]
    zeroed = {int(d): (float(ms), float(a)) for d, ms, a in ZEROED.findall(after)}
    assert set(zeroed) == {1, 2}, after[-3000:]
    assert all(ms <= 25.0 for ms, _ in zeroed.values()), zeroed
    assert max(abs(a) for _, a in zeroed.values()) > 5.0, zeroed   # it was thrusting
    assert all(r < 1.0 for r in rises_m(after)), after[-3000:]
    assert not any(alive(pid) for pid in pids.values())
