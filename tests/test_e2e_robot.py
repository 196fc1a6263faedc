"""End to end: launch/robot.py --emulate (driver on two emulated drives, VMC, planner)."""

from __future__ import annotations

import signal

import numpy as np
import yaml

from conftest import CONFIG
from graph import Probe, alive, launched


def test_robot_launcher_holds_the_leg_at_its_commanded_length(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from hop_vmc.ros_common import CONTROL_QOS, DIAGNOSTICS_QOS

    # the duration is only an upper bound: the test ends the graph with Ctrl-C once it has seen
    # enough, however long a loaded machine takes to start the processes. Two watchdogs get 2 s
    # instead of 100 ms, because on a busy test machine a process can stall for longer than that:
    # the drives' supervision of our heartbeat (the driver's process stalls; then the drives rightly
    # stop, tests/test_drive_supervision.py), and the driver's receive-lag watch (here the bus, which
    # echoes our SYNCs, lives in the emulated drives' process; a real CAN controller echoes at once)
    doc = yaml.safe_load((CONFIG / "driver.yaml").read_text())
    doc["/**"]["ros__parameters"]["drives"]["consumer_heartbeat_ms"] = 2000.0
    doc["/**"]["ros__parameters"]["drives"]["receive_lag_timeout_s"] = 2.0
    params = tmp_path / "driver.yaml"
    params.write_text(yaml.safe_dump(doc))
    with launched("robot.py", ["--emulate", "--duration", "120", "--driver-params", str(params)],
                  tmp_path / "log.txt") as graph:
        probe = Probe("hold")
        lengths: list[float] = []
        driver: dict[str, str] = {}
        probe.node.create_subscription(JointState, "/hop/leg_state", lambda m: lengths.append(m.position[0]), CONTROL_QOS)
        probe.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: [driver.update({kv.key: kv.value for kv in s.values}) for s in m.status if s.name.endswith("hop_driver")],
            DIAGNOSTICS_QOS)
        try:
            assert probe.spin_until(lambda: len(lengths) >= 1500 and "drive_states" in driver, 100, graph), \
                (len(lengths), driver, graph.output()[-3000:])
        finally:
            probe.close()
        pids = graph.child_pids()
        graph.popen.send_signal(signal.SIGINT)
        code = graph.wait(timeout_s=120)
        log = graph.output()
    assert code == 0, log[-3000:]
    held = np.array(lengths[len(lengths) // 2:])
    # the flight VMC holds l0 = 0.5 m against the emulated joints' spring-like load
    assert abs(held.mean() - 0.5) < 0.01 and held.std() < 0.005, (held.mean(), held.std())
    assert driver["fault"] == "" and "operation enabled" in driver["drive_states"], driver
    assert "drives disabled, bus closed" in log
    assert not any(alive(pid) for pid in pids.values())
    assert set(pids) == {"drives", "vmc", "planner", "scenario", "driver"}   # the drives in a process of their own
