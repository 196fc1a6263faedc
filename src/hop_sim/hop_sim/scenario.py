"""hop-scenario: run a schedule of targets and ground heights against the graph, and report.

Applies the schedules at their (sim) times, collects /hop/hop_report, /hop/sim/truth and every
/hop/current_cmd, and at the end (after --duration s, or on Ctrl-C) prints the per-hop table and
the settling summary and writes them as JSON. Started by launch/sim.py and launch/robot.py.

A run that ends by itself ends here too: when the planner stops (phase "stopped": the driver
latched a fault, or the leg is down) or a node reports an error on /diagnostics, the scenario says
what happened and when, writes it in the report ("ended") and exits with ENDED_EXIT_CODE.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, String

from hop_height.report import (
    HOP_REPORT_ADDED,
    HOP_REPORT_FIELDS,
    TRUTH_ADDED,
    TRUTH_FIELDS,
    HopRow,
    format_summary,
    format_table,
    hop_rows,
    landings_from_truth,
    segments,
)
from hop_sim.schedule import parse_schedule
from hop_vmc.conversions import MessageError, command_stamp_ns, labelled_from_msg
from hop_vmc.ros_common import CONTROL_QOS, DIAGNOSTICS_QOS, ERROR_LEVEL, LATCHED_QOS, REPORT_QOS, SETPOINT_QOS, run

POLL_S = 0.005
ENDED_EXIT_CODE = 3
#: Nodes whose error on /diagnostics ends the run.
WATCHED_NODES = ("hop_driver", "hop_planner", "hop_sim")
END_GRACE_S = 0.5
PLANNER_STOPPED = "the planner stopped"   # until its /diagnostics give the reason
#: The hop report's fields the JSON report's "speeds" keep (forward.enabled; NaN on the rail)
SPEED_FIELDS = ("t_landing_s", "speed_target_m_s", "speed_measured_m_s", "touchdown_angle_rad")


class ScenarioNode(Node):
    def __init__(self, args: argparse.Namespace) -> None:
        self._args = args
        self._targets = parse_schedule(args.targets)
        self._grounds = parse_schedule(args.grounds)
        self._speeds = parse_schedule(args.speeds)   # all sent when due, the one at 0 s at the start
        # (this node's time, label, the newest /hop/sim/truth stamp then: the hops' own time)
        self._changes: list[tuple[float, str, float | None]] = []
        self._stamp_s: float | None = None    # the newest /hop/sim/truth stamp [s]
        self._origin_s: float | None = None   # the truth's time at this node's start [s]
        self._reports: list[dict[str, float]] = []
        self._landings: list[tuple[float, float]] = []   # (true touchdown time, true rise)
        self._max_cmd_a = 0.0
        self._nan_cmds = 0
        self._cmds = 0
        self._phases: list[str] = []
        self._sim_diag: dict[str, str] = {}
        self.finished = False
        self.exit_code = 0
        self.ended: dict[str, Any] | None = None   # how the run ended by itself (None: it did not)
        self._ground_seen: tuple[float, float] | None = None   # (height, stamp) of the last truth
        self._ground_moves: list[tuple[float, float]] = []     # _see_ground
        self._end_at_s = math.inf
        self._t0: float | None = None
        super().__init__("hop_scenario", parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, args.sim_time)])
        self._target_pub = self.create_publisher(Float64, "/hop/target_height", SETPOINT_QOS)
        self._ground_pub = self.create_publisher(Float64, "/hop/sim/ground_height", SETPOINT_QOS)
        self._speed_pub = self.create_publisher(Float64, "/hop/target_speed", SETPOINT_QOS) if self._speeds else None
        self.create_subscription(Float64MultiArray, "/hop/hop_report", self._on_report, REPORT_QOS)
        self.create_subscription(Float64MultiArray, "/hop/sim/truth", self._on_truth, CONTROL_QOS)
        if args.watch_commands:  # every command at 500 Hz: costs a fourth process in each lockstep step
            self.create_subscription(Float64MultiArray, "/hop/current_cmd", self._on_cmd, CONTROL_QOS)
        self.create_subscription(String, "/hop/phase", self._on_phase, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        self.create_timer(POLL_S, self._on_poll)
        for t, v in self._targets:
            if t == 0.0:
                self._changes.append((0.0, f"target {v:.2f} m", None))
        for t, v in self._grounds:
            if t == 0.0:
                self._changes.append((0.0, f"ground {v:.2f} m", None))
        self._targets = [(t, v) for t, v in self._targets if t > 0.0]
        self._grounds = [(t, v) for t, v in self._grounds if t > 0.0]

    def _now(self) -> float:
        """Sim time, or wall time since the scenario started (schedules count from the start)."""
        now = self.get_clock().now().nanoseconds * 1e-9
        if self._args.sim_time:
            return now
        if self._t0 is None:
            self._t0 = now
        return now - self._t0

    def _on_poll(self) -> None:
        now = self._now()
        while self._targets and self._targets[0][0] <= now:
            t, v = self._targets.pop(0)
            self._target_pub.publish(Float64(data=v))
            self._changes.append((now, f"target {v:.2f} m", self._stamp_s))
            self.get_logger().info(f"t = {now:.2f} s: target {v:.3f} m")
        while self._grounds and self._grounds[0][0] <= now:
            t, v = self._grounds.pop(0)
            self._ground_pub.publish(Float64(data=v))
            self._changes.append((now, f"ground {v:.2f} m", self._stamp_s))
            self.get_logger().info(f"t = {now:.2f} s: ground {v:.3f} m")
        while self._speeds and self._speeds[0][0] <= now and self._speed_pub is not None:
            t, v = self._speeds.pop(0)
            self._speed_pub.publish(Float64(data=v))
            self._changes.append((now, f"speed {v:+.2f} m/s", self._stamp_s))
            self.get_logger().info(f"t = {now:.2f} s: speed {v:+.3f} m/s")
        if self._args.duration and now >= self._args.duration:
            self.finished = True  # ends the spin loop; on_exit writes the report
        if self.ended is not None and now >= self._end_at_s:
            self.finished = True

    def _on_report(self, msg: Float64MultiArray) -> None:
        try:
            self._reports.append(labelled_from_msg(msg, HOP_REPORT_FIELDS, HOP_REPORT_ADDED))
        except MessageError as err:
            self.get_logger().warning(f"hop report ignored: {err}")

    def _on_truth(self, msg: Float64MultiArray) -> None:
        try:
            truth = labelled_from_msg(msg, TRUTH_FIELDS, TRUTH_ADDED)
        except MessageError:
            return
        ns = command_stamp_ns(msg)
        if ns is not None:
            self._stamp_s = ns * 1e-9
            if self._origin_s is None:
                self._origin_s = self._stamp_s - self._now()
        if self._stamp_s is not None:
            self._see_ground(truth["ground_height_m"], self._stamp_s)
        landing = landings_from_truth([truth])
        if landing and (not self._landings or self._landings[-1][0] != landing[0][0]):
            self._landings.append(landing[0])

    def _see_ground(self, height_m: float, stamp_s: float) -> None:
        """The ground's moves as the truth shows them: (the last stamp at the old height, the first
        at the new one). A change is applied when the simulator gets it, which on a loaded machine
        can be a second of sim time after this node's schedule said so."""
        last = self._ground_seen
        if last is not None and height_m != last[0]:
            self._ground_moves.append((last[1], stamp_s))
        self._ground_seen = (height_m, stamp_s)

    def _on_cmd(self, msg: Float64MultiArray) -> None:
        self._cmds += 1
        if not all(math.isfinite(v) for v in msg.data):
            self._nan_cmds += 1
            return
        if msg.data:
            self._max_cmd_a = max(self._max_cmd_a, max(abs(v) for v in msg.data))

    def _on_phase(self, msg: String) -> None:
        self._phases.append(msg.data)
        if msg.data == "stopped":
            self._end("hop_planner", PLANNER_STOPPED)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith("hop_sim"):
                self._sim_diag = {kv.key: kv.value for kv in st.values}
            node = next((n for n in WATCHED_NODES if st.name.endswith(n)), None)
            if node is None or st.level != ERROR_LEVEL:
                continue
            if self.ended is not None and node == "hop_planner" and self.ended["what"] == PLANNER_STOPPED:
                self.ended["what"] = st.message   # the planner's reason, after its phase said "stopped"
            else:
                self._end(node, st.message)

    def _end(self, node: str, what: str) -> None:
        if self.ended is not None:
            return
        now = self._now()
        self.ended = {"t_s": now, "node": node, "what": what}
        self.get_logger().error(f"the run ended at t = {now:.2f} s: {node}: {what}")
        self.exit_code = ENDED_EXIT_CODE
        # a moment more for the other nodes' words on it (the planner's reason, the driver's fault)
        self._end_at_s = now + END_GRACE_S

    def rows(self) -> list[HopRow]:
        return hop_rows(self._reports, self._landings)

    def on_exit(self) -> None:
        rows = self.rows()
        # the hops carry their joint states' stamps: sim time (the truth's, in real time its own
        # count from 0, which lags the wall when the machine is slow; in lockstep this node's clock
        # too), or the wall clock of the drives' SYNCs (epoch) with no truth, while the changes count
        # from this node's start
        if self._args.sim_time:
            offset, changes = 0.0, [(t, label) for t, label, _ in self._changes]
        elif self._origin_s is not None:
            offset = self._origin_s
            changes = [(offset + t if stamp is None else stamp, label) for t, label, stamp in self._changes]
        else:
            offset = self._t0 or 0.0
            changes = [(offset + t, label) for t, label, _ in self._changes]
        segs = [replace(seg, start_s=seg.start_s - offset) for seg in segments(rows, changes)]
        print(format_table(rows))
        print()
        print(format_summary(segs))
        result: dict[str, Any] = {
            "duration_s": self._now(), "hops": [asdict(r) for r in rows],
            "segments": [{"start_s": s.start_s, "label": s.label, "hops": len(s.rows),
                          "settled_at_hop": s.hops_to_settle(), "max_error_from_hop3_m": s.worst_after()[0],
                          "max_true_error_from_hop3_m": s.worst_after()[1],
                          "max_true_error_from_hop2_m": s.worst_after(2)[1]} for s in segs],
            "current_commands": self._cmds, "max_current_cmd_a": self._max_cmd_a, "nan_current_cmds": self._nan_cmds,
            "phases_seen": sorted(set(self._phases)), "sim_diagnostics": self._sim_diag,
            "ended": self.ended,
            "ground_moves_s": [list(m) for m in self._ground_moves],   # truth stamps, as the hops' times
            "speeds": [{k: r[k] for k in SPEED_FIELDS} for r in self._reports],   # NaN on the rail
        }
        if self._args.speeds:
            print("\n t_land [s]  speed target / measured [m/s]  touchdown angle [rad]")
            for r in self._reports:
                print(f"{r['t_landing_s']:11.2f}  {r['speed_target_m_s']:+6.2f} / {r['speed_measured_m_s']:+6.3f}"
                      f"          {r['touchdown_angle_rad']:+.3f}")
        if self.ended is not None:
            print(f"\nthe run ended at t = {self.ended['t_s']:.2f} s: {self.ended['node']}: {self.ended['what']}")
        if self._args.out:
            path = Path(self._args.out)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(result, indent=1, default=float))
            print(f"\nreport: {path}")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="hop-scenario", description=__doc__.splitlines()[0])
    parser.add_argument("--targets", default="", help="target heights, value@seconds,... [m]")
    parser.add_argument("--grounds", default="", help="ground heights, value@seconds,... [m]")
    parser.add_argument("--speeds", default="", help="forward speeds, value@seconds,... [m/s] (a planar boom)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many (sim) seconds; 0: never")
    parser.add_argument("--sim-time", action="store_true", help="use /clock (lockstep simulator)")
    parser.add_argument("--out", default="", help="JSON file for the report")
    parser.add_argument("--watch-commands", action="store_true",
                        help="also check every /hop/current_cmd itself (the simulator counts them anyway)")
    args, _ = parser.parse_known_args(argv)
    parse_schedule(args.targets)
    parse_schedule(args.grounds)
    parse_schedule(args.speeds)
    return args


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = parse_args(sys.argv[1:] if argv is None else argv)
    except ValueError as err:
        print(f"hop-scenario: {err}", file=sys.stderr)
        return 2
    return run(lambda: ScenarioNode(args), [])


if __name__ == "__main__":
    sys.exit(main())
