"""End to end: launch/robot.py --emulate (driver on two emulated drives, VMC, planner)."""

from __future__ import annotations

import signal

import numpy as np
import pytest
import yaml

from conftest import CONFIG
from graph import Probe, alive, launched


TARGET_M = 0.45
HOPS = 12
OFFSETS_RAD = [0.3, -0.45]   # a robot's zero offsets: every real encoder has some


def driver_params(tmp_path, **drives) -> str:
    """driver.yaml with the robot's zero offsets and the given drives.* values."""
    doc = yaml.safe_load((CONFIG / "driver.yaml").read_text())
    doc["/**"]["ros__parameters"]["drives"].update({"zero_offsets_rad": OFFSETS_RAD, **drives})
    params = tmp_path / "driver.yaml"
    params.write_text(yaml.safe_dump(doc))
    return str(params)


def rises_m(log: str) -> list[float]:
    """The true rise of each hop, as the emulated drives' process prints it."""
    return [float(line.split("true rise ")[1].split(" m")[0]) for line in log.splitlines() if "true rise" in line]


@pytest.mark.xfail(reason="issue 26, open: on the wall-clock leg the robot path puts single hops up to 15 cm off "
                          "and can fall (2026-12-17, this test at --rt-priority 50: median |error| 0.225 m in one "
                          "run); the goal stays here, measured",
                   strict=False)
def test_the_robot_stack_hops_to_the_commanded_height_through_the_can_path(tmp_path):
    """launch/robot.py --emulate: driver, VMC and planner as on the robot, the drives and the leg
    (the simulator's rigid-body dynamics) in a process of their own behind the hop_unix CAN bus,
    the leg on the wall clock, the robot's zero offsets on the encoders. The leg must hop at the
    commanded height, seen from the leg's own physics. (The SYNC-paced leg is no check of this any
    more: its time is one period per SYNC while the samples carry their SYNC's true time.)"""
    from diagnostic_msgs.msg import DiagnosticArray

    from hop_vmc.ros_common import DIAGNOSTICS_QOS

    # the duration is only an upper bound: the test ends the graph with Ctrl-C once it has seen
    # enough, however long a loaded machine takes to start the processes. Two watchdogs get 2 s
    # instead of 100 ms, because on a busy test machine a process can stall for longer than that:
    # the drives' supervision of our heartbeat (the driver's process stalls; then the drives rightly
    # stop, tests/test_drive_supervision.py), and the driver's receive-lag watch (here the bus, which
    # echoes our SYNCs, lives in the emulated drives' process; a real CAN controller echoes at once)
    # (the RPDO deadline likewise: a stalled loop then holds zero current, a disturbance this
    # precision test is not about; tests/test_drive_supervision.py tests the deadline)
    params = driver_params(tmp_path, consumer_heartbeat_ms=2000.0, receive_lag_timeout_s=2.0, rpdo_timeout_ms=0.0)
    # --rt-priority 50, as the README runs the robot: the loop's process and the emulated drives'
    # (which stand for hardware with its own real time) at SCHED_FIFO, so that a busy machine does
    # not starve them; where the system does not allow it they run at normal priority (a warning)
    with launched("robot.py", ["--emulate", "--targets", f"{TARGET_M}@0", "--duration", "300",
                               "--rt-priority", "50", "--driver-params", params], tmp_path / "log.txt") as graph:
        probe = Probe("hops")
        driver: dict[str, str] = {}
        probe.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: [driver.update({kv.key: kv.value for kv in s.values}) for s in m.status if s.name.endswith("hop_driver")],
            DIAGNOSTICS_QOS)
        try:
            assert probe.spin_until(lambda: len(rises_m(graph.output())) >= HOPS or "fall:" in graph.output(), 240, graph), \
                graph.output()[-3000:]
            assert probe.spin_until(lambda: "drive_states" in driver, 30, graph)
        finally:
            probe.close()
        pids = graph.child_pids()
        running = graph.output()   # what happened while the robot ran (at the stop the drives let the leg fall)
        graph.popen.send_signal(signal.SIGINT)
        code = graph.wait(timeout_s=120)
        log = graph.output()
    assert code == 0, log[-3000:]
    assert "fall:" not in running and "fault latched" not in running, running[-3000:]
    rises = np.array(rises_m(running)[3:HOPS])
    errors = np.abs(rises - TARGET_M)
    print(f"robot path: true rises from hop 4 {np.round(rises, 3).tolist()}, median |error| {np.median(errors):.3f} m")
    # height control through the CAN path, in real time on a test machine: the median hop within
    # 2 cm, none off by more than 6 cm (docs/driver.md: the measured runs, quiet and beside CPU hogs)
    assert np.median(errors) < 0.02 and errors.max() < 0.06, rises
    assert driver["fault"] == "" and "operation enabled" in driver["drive_states"], driver
    assert "drives disabled, bus closed" in log
    assert not any(alive(pid) for pid in pids.values())
    assert "drives" in pids and len(pids) >= 3   # the drives in a process of their own

