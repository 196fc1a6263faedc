"""hop-analyze: a bag of a hop run -> per-hop table (CSV), the paper's figures and a Markdown report.

    hop-analyze BAG [--out DIR] [--robot-params FILE] [--window T0,T1] [--animate [--fps N]]

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hop_height.bag import BagError, open_reader
from hop_height.contact import CONTACT_FORCE_FIELDS
from hop_height.leg_markers import Shape, leg_shapes
from hop_height.leg_view import STANCE_PHASES, TrunkEstimate, ViewParams, track, view_params
from hop_height.report import (
    HOP_REPORT_ADDED,
    HOP_REPORT_FIELDS,
    SETTLE_HOP,
    TOLERANCE_M,
    TRUTH_ADDED,
    TRUTH_FIELDS,
    HopRow,
    Segment,
    format_summary,
    format_table,
    hop_rows,
    landings_from_truth,
    segments,
)
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.conversions import MessageError, command_stamp_ns, current_cmd_from_msg, labelled_from_msg
from hop_vmc.kinematics import cartesian_jacobian, leg_polar

PHASE_COLOURS = {"flight": "#ffffff", "touchdown": "#cfe3ff", "bottom": "#ffd9a8", "takeoff": "#ffb3b3",
                 "liftoff": "#e3f5d0"}
WINDOW_HOPS = 3          # the leg figure shows this many hops by default
ANIMATION_FPS = 25       # frames per second of --animate (real time)
MAX_FRAMES = 1500        # --animate refuses longer windows (a minute at 25 fps)
SUMMIT_LEAD_S = 0.15     # a hop's target line shows from this long before its liftoff
LINE_POINTS_PER_M = 300.0   # a marker's line width [m] drawn in the animation's points (72 dpi, ~4 in wide)
CSV_FIELDS = ("hop", "t_landing_s", "t_bottom_s", "target_m", "predicted_m", "measured_m", "true_m", "error_m",
              "true_error_m", "estimate_error_m", "k_n_per_m", "h_b_m", "peak_current_a", "segment")


@dataclass
class RunData:
    """What the bag holds, as arrays; empty where a topic is missing."""
    topics: dict[str, int] = field(default_factory=dict)
    js_t: np.ndarray = field(default_factory=lambda: np.zeros(0))           # stamp [s]
    js_recv_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    js_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    qd: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    effort: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))   # NaN where a joint state had none
    cmd_recv_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cmd_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    current_a: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    reports: list[dict[str, float]] = field(default_factory=list)
    truths: list[dict[str, float]] = field(default_factory=list)
    truth_recv_ns: list[int] = field(default_factory=list)
    phases: list[tuple[int, str]] = field(default_factory=list)           # (receive ns, phase)
    targets: list[tuple[int, float]] = field(default_factory=list)
    grounds: list[tuple[int, float]] = field(default_factory=list)
    force_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    # /hop/contact_force fx, fz, fz raw, link scale
    force_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    notes: list[str] = field(default_factory=list)

    def sim_time(self, recv_ns: Sequence[int] | np.ndarray) -> np.ndarray:
        """Receive times -> the joint-state time line."""
        recv = np.asarray(recv_ns, dtype=float)
        if len(self.js_recv_ns) == 0:
            return np.full(recv.shape, math.nan)
        return np.interp(recv, self.js_recv_ns.astype(float), self.js_t)


class _Rows:
    """What read_run collects from a bag, topic by topic, before it becomes RunData's arrays."""

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = joints
        self.js_t: list[float] = []
        self.js_recv: list[int] = []
        self.js_stamp: list[int] = []
        self.q: list[list[float]] = []
        self.qd: list[list[float]] = []
        self.eff: list[list[float]] = []
        self.cmd_recv: list[int] = []
        self.cmd_stamp: list[int] = []
        self.cur: list[Any] = []
        self.force_stamp: list[int] = []
        self.force: list[list[float]] = []
        self.bad = {"joint_states": 0, "current_cmd": 0, "hop_report": 0, "truth": 0, "contact_force": 0}
        self._index: tuple[int, ...] = ()
        self._names: tuple[str, ...] | None = None

    def joint_state(self, d: RunData, msg: Any, recv: int) -> None:
        try:
            if tuple(msg.name) != self._names:
                self._index = tuple(list(msg.name).index(j) for j in self.joints)
                self._names = tuple(msg.name)
            index = self._index
            qq = [msg.position[i] for i in index]
            vv = [msg.velocity[i] for i in index]
            ee = ([msg.effort[i] for i in index] if len(msg.effort) == len(msg.position)
                  else [math.nan] * len(index))
        except (ValueError, IndexError):
            self.bad["joint_states"] += 1
            return
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.js_stamp.append(stamp)
        self.js_t.append(stamp * 1e-9)
        self.js_recv.append(recv)
        self.q.append(qq)
        self.qd.append(vv)
        self.eff.append(ee)

    def current_cmd(self, d: RunData, msg: Any, recv: int) -> None:
        try:
            current, stamp = current_cmd_from_msg(msg, 2)
        except MessageError:
            self.bad["current_cmd"] += 1
            return
        self.cmd_recv.append(recv)
        self.cmd_stamp.append(-1 if stamp is None else stamp)
        self.cur.append(current)

    def hop_report(self, d: RunData, msg: Any, recv: int) -> None:
        try:
            d.reports.append(labelled_from_msg(msg, HOP_REPORT_FIELDS, HOP_REPORT_ADDED))
        except MessageError:
            self.bad["hop_report"] += 1

    def truth(self, d: RunData, msg: Any, recv: int) -> None:
        try:
            d.truths.append(labelled_from_msg(msg, TRUTH_FIELDS, TRUTH_ADDED))
            d.truth_recv_ns.append(recv)
        except MessageError:
            self.bad["truth"] += 1

    def contact_force(self, d: RunData, msg: Any, recv: int) -> None:
        try:
            try:
                row = labelled_from_msg(msg, CONTACT_FORCE_FIELDS)
            except MessageError:   # a bag from before the link scale was published
                row = {**labelled_from_msg(msg, CONTACT_FORCE_FIELDS[:3]), "link_scale": math.nan}
            stamp = command_stamp_ns(msg)
            if stamp is None:
                raise MessageError("contact force without its joint-state stamp")
            self.force_stamp.append(stamp)
            self.force.append([row[name] for name in CONTACT_FORCE_FIELDS])
        except MessageError:
            self.bad["contact_force"] += 1

    def into(self, d: RunData) -> None:
        if self.js_t:
            d.js_t, d.js_recv_ns = np.array(self.js_t), np.array(self.js_recv, dtype=np.int64)
            d.js_stamp_ns = np.array(self.js_stamp)
            d.q, d.qd = np.array(self.q, dtype=float), np.array(self.qd, dtype=float)
            d.effort = np.array(self.eff, dtype=float)
        if self.cur:
            d.cmd_recv_ns, d.cmd_stamp_ns = np.array(self.cmd_recv, dtype=np.int64), np.array(self.cmd_stamp,
                                                                                                dtype=np.int64)
            d.current_a = np.array(self.cur, dtype=float)
        if self.force:
            d.force_stamp_ns, d.force_n = np.array(self.force_stamp, dtype=np.int64), np.array(self.force, dtype=float)
        for name, count in self.bad.items():
            if count:
                d.notes.append(f"{count} malformed {name} messages were skipped")


def read_run(bag: Path, joints: Sequence[str]) -> RunData:
    """Every topic the analysis uses, from a rosbag2 bag."""
    d = RunData()
    rows = _Rows(joints)
    handlers = {
        "/joint_states": rows.joint_state, "/hop/current_cmd": rows.current_cmd, "/hop/hop_report": rows.hop_report,
        "/hop/sim/truth": rows.truth, "/hop/contact_force": rows.contact_force,
        "/hop/phase": lambda d, msg, recv: d.phases.append((recv, str(msg.data))),
        "/hop/target_height": lambda d, msg, recv: d.targets.append((recv, float(msg.data))),
        "/hop/sim/ground_height": lambda d, msg, recv: d.grounds.append((recv, float(msg.data))),
    }
    with open_reader(bag) as reader:
        for conn in reader.connections:
            d.topics[conn.topic] = d.topics.get(conn.topic, 0) + conn.msgcount
        conns = [c for c in reader.connections if c.topic in handlers]
        for conn, recv, raw in reader.messages(connections=conns):
            handlers[conn.topic](d, reader.deserialize(raw, conn.msgtype), recv)
    rows.into(d)
    return d


@dataclass(frozen=True)
class Timing:
    period_ms: np.ndarray
    latency_ms: np.ndarray

    def stats(self, values: np.ndarray) -> dict[str, float]:
        if len(values) == 0:
            return {"n": 0, "p50": math.nan, "p99": math.nan, "max": math.nan}
        return {"n": len(values), "p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
                "max": float(np.max(values))}


def timing(d: RunData) -> Timing:
    """Joint-state period (receive times) and, for each command, the time from the joint state it
    answers (matched by the stamp it carries) to the command, both as the recorder received them."""
    period = np.diff(d.js_recv_ns) * 1e-6 if len(d.js_recv_ns) > 1 else np.zeros(0)
    latency = np.zeros(0)
    if len(d.cmd_recv_ns) and len(d.js_stamp_ns):
        first_recv: dict[int, int] = {}
        for stamp, recv in zip(d.js_stamp_ns.tolist(), d.js_recv_ns.tolist()):
            first_recv.setdefault(stamp, recv)   # a repeated state (the sim waiting at start): the first
        pairs = [(recv, first_recv[s]) for s, recv in zip(d.cmd_stamp_ns.tolist(), d.cmd_recv_ns.tolist())
                 if s in first_recv]
        latency = np.array([(c - j) * 1e-6 for c, j in pairs])
    return Timing(period, latency)


def changes(d: RunData) -> list[tuple[float, str]]:
    """Target and ground changes on the joint-state time line; the start counts as one."""
    out = [(0.0 if not len(d.js_t) else float(d.js_t[0]), "start")]
    for (recv, value), t in zip(d.targets, d.sim_time([r for r, _ in d.targets])):
        out.append((float(t), f"target {value:.2f} m"))
    for (recv, value), t in zip(d.grounds, d.sim_time([r for r, _ in d.grounds])):
        out.append((float(t), f"ground {value:.2f} m"))
    return sorted(out)


def phase_spans(d: RunData) -> list[tuple[float, float, str]]:
    if not d.phases or not len(d.js_t):
        return []
    times = d.sim_time([r for r, _ in d.phases])
    names = [p for _, p in d.phases]
    ends = list(times[1:]) + [float(d.js_t[-1])]
    return [(float(a), float(b), n) for a, b, n in zip(times, ends, names) if b > a]


def write_csv(path: Path, rows: Sequence[HopRow], segs: Sequence[Segment]) -> None:
    seg_of = {id(r): s.label for s in segs for r in s.rows}
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for i, r in enumerate(rows, 1):
            w.writerow([i, f"{r.t_landing_s:.4f}", f"{r.t_bottom_s:.4f}", f"{r.target_m:.4f}", f"{r.predicted_m:.4f}",
                        f"{r.measured_m:.4f}", f"{r.true_m:.4f}", f"{r.error_m:.4f}", f"{r.true_error_m:.4f}",
                        f"{r.estimate_error_m:.4f}", f"{r.k_n_per_m:.1f}", f"{r.h_b_m:.4f}",
                        f"{r.peak_current_a:.2f}", seg_of.get(id(r), "")])


# ---------------------------------------------------------------------------------------------
# figures

def _shade(ax: Any, spans: Sequence[tuple[float, float, str]], t0: float, t1: float) -> None:
    for a, b, name in spans:
        if b < t0 or a > t1 or name == "flight":
            continue
        ax.axvspan(max(a, t0), min(b, t1), color=PHASE_COLOURS.get(name, "#eeeeee"), lw=0, zorder=0)


def _finish(fig: Any, ax: Any, path: Path, xlabel: str, ylabel: str, title: str) -> None:
    """A per-hop figure's labels, grid and legend; saved to path and closed."""
    import matplotlib.pyplot as plt
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_summit(path: Path, rows: Sequence[HopRow], d: RunData) -> None:
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4))
    t = np.array([r.t_landing_s for r in rows])
    ax.step(t, [r.target_m for r in rows], where="post", color="k", lw=1.2, label="target")
    ax.plot(t, [r.predicted_m for r in rows], "s", ms=3, mfc="none", color="tab:gray", label="predicted (map)")
    ax.plot(t, [r.measured_m for r in rows], "o", ms=4, color="tab:blue", label="measured (flight time)")
    true = np.array([r.true_m for r in rows])
    if np.isfinite(true).any():
        ax.plot(t, true, "x", ms=5, color="tab:red", label="true (simulator)")
    _finish(fig, ax, path, "time of landing [s]", "summit height [m]",
            "Summit height against target (paper Fig. 10 and 13)")


def figure_speed(path: Path, d: RunData) -> bool:
    """The forward speed per hop (a planar boom): target, measured, and the simulator's trunk speed
    where the bag has it; False (no figure) when no hop reported a speed target (the rail)."""
    hops = [r for r in d.reports if math.isfinite(r.get("speed_target_m_s", math.nan))]
    if not hops:
        return False
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4))
    t = np.array([r["t_landing_s"] for r in hops])
    ax.step(t, [r["speed_target_m_s"] for r in hops], where="post", color="k", lw=1.2, label="target")
    ax.plot(t, [r["speed_measured_m_s"] for r in hops], "o", ms=4, color="tab:blue", label="measured (the hop's)")
    true = np.array([tr.get("trunk_forward_velocity_m_s", math.nan) for tr in d.truths])
    if np.isfinite(true).any() and d.truth_recv_ns:
        ax.plot(d.sim_time(d.truth_recv_ns), true, lw=0.6, color="tab:red", alpha=0.6, label="trunk (simulator)")
    _finish(fig, ax, path, "time [s]", "forward speed [m/s]", "Forward speed on the boom (docs/forward.md)")
    return True


def figure_leg(path: Path, d: RunData, model: RobotModel, window: tuple[float, float]) -> None:
    import matplotlib.pyplot as plt
    t0, t1 = window
    sel = (d.js_t >= t0) & (d.js_t <= t1)
    leg = leg_polar(model.geometry, d.q[sel], d.qd[sel])
    toe_v = (cartesian_jacobian(model.geometry, d.q[sel]) @ d.qd[sel][..., None])[..., 0]
    spans = phase_spans(d)
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    axes[0].plot(d.js_t[sel], leg.length_m, color="tab:blue")
    axes[0].set_ylabel("leg length l [m]")
    if len(d.cmd_recv_ns):
        tc = d.sim_time(d.cmd_recv_ns)
        csel = (tc >= t0) & (tc <= t1)
        for j in range(d.current_a.shape[1]):
            axes[1].plot(tc[csel], d.current_a[csel, j], label=f"joint {j + 1}")
        axes[1].axhline(model.actuator.current_limit_a, color="k", lw=0.6, ls="--")
        axes[1].axhline(-model.actuator.current_limit_a, color="k", lw=0.6, ls="--")
        axes[1].legend(loc="upper right", fontsize=8)
    else:
        axes[1].text(0.5, 0.5, "no /hop/current_cmd in the bag", ha="center", transform=axes[1].transAxes)
    axes[1].set_ylabel("motor current [A]")
    axes[2].plot(d.js_t[sel], toe_v[:, 1], color="tab:green", label="vertical")
    axes[2].plot(d.js_t[sel], np.hypot(toe_v[:, 0], toe_v[:, 1]), color="tab:olive", lw=0.8, label="|v|")
    axes[2].set_ylabel("toe velocity\nrel. to hip [m/s]")
    axes[2].legend(loc="upper right", fontsize=8)
    if len(d.force_stamp_ns):
        tf = d.force_stamp_ns * 1e-9
        fsel = (tf >= t0) & (tf <= t1)
        axes[3].plot(tf[fsel], d.force_n[fsel, 1], color="tab:red", label="F_z (low-passed: touchdown)")
        axes[3].plot(tf[fsel], d.force_n[fsel, 2], color="tab:purple", lw=0.7, label="F_z unfiltered (liftoff)")
        axes[3].plot(tf[fsel], d.force_n[fsel, 0], color="tab:gray", lw=0.7, label="F_x")
        axes[3].legend(loc="upper right", fontsize=8)
    else:
        axes[3].text(0.5, 0.5, "no /hop/contact_force in the bag (contact.estimate off?)", ha="center",
                     transform=axes[3].transAxes)
    axes[3].set_ylabel("toe ground force,\nestimated [N]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        _shade(ax, spans, t0, t1)
        ax.grid(alpha=0.3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=PHASE_COLOURS[p]) for p in ("touchdown", "bottom", "takeoff")]
    if spans:
        axes[0].legend(handles, ["touchdown", "bottom", "takeoff"], loc="lower right", ncol=3, fontsize=8)
    axes[0].set_title("Leg length, motor current, toe velocity and the estimated ground force with the phases "
                      "(paper Fig. 8 and 11)",
                      fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_timing(path: Path, tm: Timing, period_s: float) -> None:
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for ax, values, title in ((axes[0], tm.period_ms, "joint-state period"),
                              (axes[1], tm.latency_ms, "joint state -> current command")):
        if len(values):
            hi = max(float(np.percentile(values, 99.9)), 1e-3)
            ax.hist(np.clip(values, 0, hi), bins=80, color="tab:blue")
            s = tm.stats(values)
            ax.set_title(f"{title}\np50 {s['p50']:.2f}  p99 {s['p99']:.2f}  max {s['max']:.2f} ms", fontsize=9)
        else:
            ax.set_title(f"{title}: no data", fontsize=9)
        ax.set_xlabel("[ms]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].axvline(period_s * 1e3, color="k", lw=0.8, ls="--")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def phase_at(d: RunData, t_s: np.ndarray) -> list[str]:
    """The planner's phase at each time (the last phase published before it); 'flight' before any."""
    spans = phase_spans(d)
    starts = np.array([a for a, _, _ in spans])
    names = [n for _, _, n in spans]
    if not spans:
        return ["flight"] * len(t_s)
    idx = np.searchsorted(starts, t_s, side="right") - 1
    return [names[i] if i >= 0 else "flight" for i in idx]


def draw_shapes(ax: Any, shapes: Sequence[Shape]) -> None:
    """leg_markers.Shape (the /hop/leg_markers shapes) as matplotlib artists in the x-z plane."""
    import matplotlib.patches as patches
    for s in shapes:
        x, _, z = s.position
        if s.kind in ("cube", "cylinder"):
            w, h = s.scale[0], s.scale[2]
            ax.add_patch(patches.Rectangle((x - w / 2, z - h / 2), w, h, color=s.rgba[:3], alpha=s.rgba[3], lw=0))
        elif s.kind == "sphere":
            ax.add_patch(patches.Circle((x, z), s.scale[0] / 2, color=s.rgba[:3], alpha=s.rgba[3]))
        elif s.kind in ("line_list", "line_strip"):
            pts = np.array([(p[0], p[2]) for p in s.points])
            width_pt = max(1.0, s.scale[0] * LINE_POINTS_PER_M)
            if s.kind == "line_list":
                for a, b in zip(pts[::2], pts[1::2]):
                    ax.plot([a[0], b[0]], [a[1], b[1]], color=s.rgba[:3], lw=width_pt, solid_capstyle="round")
            else:
                ax.plot(pts[:, 0], pts[:, 1], color=s.rgba[:3], lw=width_pt)
        elif s.kind == "text":
            ax.text(x - 0.3, z, s.text, color=s.rgba[:3], fontsize=9, va="center")


def _animation_frames(d: RunData, window: tuple[float, float], fps: int) -> tuple[float, float, int]:
    """The window's start and end within the joint states, and its frames (a ValueError says why none)."""
    if len(d.js_t) < 2:
        raise ValueError("--animate needs /joint_states in the bag")
    t0, t1 = max(window[0], float(d.js_t[0])), min(window[1], float(d.js_t[-1]))
    frames = int((t1 - t0) * fps) + 1
    if frames < 2:
        raise ValueError(f"--animate: the window {window[0]:.2f}-{window[1]:.2f} s and the joint states "
                         f"({float(d.js_t[0]):.2f}-{float(d.js_t[-1]):.2f} s) share less than two frames at {fps} fps")
    if frames > MAX_FRAMES:
        raise ValueError(f"--animate: a window of {t1 - t0:.1f} s is {frames} frames, more than {MAX_FRAMES}; "
                         "choose a shorter --window")
    return t0, t1, frames


def animate(out: Path, d: RunData, model: RobotModel, view: ViewParams, window: tuple[float, float],
            fps: int = ANIMATION_FPS) -> Path:
    """leg.gif (leg.mp4 with ffmpeg) of the window; see the module docstring."""
    import shutil

    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    t0, t1, frames = _animation_frames(d, window, fps)
    phases = phase_at(d, d.js_t)
    stance = np.array([p in STANCE_PHASES for p in phases])
    hip, ground, xs = track(view, model, d.js_t, d.q, d.qd, stance)
    reports = [r for r in d.reports if math.isfinite(r.get("t_liftoff_s", math.nan))]
    lo_idx = {id(r): int(np.searchsorted(d.js_t, r["t_liftoff_s"])) for r in reports}
    in_window = (d.js_t >= t0) & (d.js_t <= t1) & np.isfinite(hip)
    z_lo = float(np.min(ground[in_window])) - 0.1 if in_window.any() else -0.1
    z_hi = float(np.max(hip[in_window])) + 0.35 if in_window.any() else 1.5
    fig, ax = plt.subplots(figsize=(4.0, 6.0 * min(1.6, max(0.8, (z_hi - z_lo) / 1.4))))

    def frame(k: int) -> None:
        t = t0 + k / fps
        i = min(int(np.searchsorted(d.js_t, t)), len(d.js_t) - 1)
        ax.clear()
        x = float(xs[i]) if math.isfinite(xs[i]) else 0.0   # on a boom the view follows the trunk
        ax.set_xlim(x - 0.35, x + 0.65)
        ax.set_ylim(z_lo, z_hi)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("height [m]")
        est = TrunkEstimate(float(hip[i]), float(ground[i]), bool(stance[i]), x)
        if math.isfinite(est.hip_m):
            draw_shapes(ax, leg_shapes(model.geometry, d.q[i], est, phases[i]))
        current = [r for r in reports if r["t_liftoff_s"] - SUMMIT_LEAD_S <= t]
        if current and lo_idx[id(current[-1])] < len(d.js_t):   # this hop: its target, its summit once landed
            r = current[-1]
            base = float(hip[lo_idx[id(r)]])
            ax.axhline(base + r["target_m"], color="k", lw=0.8, ls="--")
            ax.text(x + 0.64, base + r["target_m"], f"target {r['target_m']:.2f} m", ha="right", va="bottom",
                    fontsize=7)
            if t >= r["t_landing_s"]:
                ax.plot([x + 0.05, x + 0.3], [base + r["measured_m"]] * 2, color="tab:blue", lw=2)
                ax.text(x + 0.64, base + r["measured_m"], f"measured {r['measured_m']:.2f} m", ha="right", va="top",
                        fontsize=7, color="tab:blue")
        ax.set_title(f"t = {t:6.2f} s   {phases[i]}", fontsize=9, family="monospace")

    fig.subplots_adjust(left=0.2, right=0.97, top=0.95, bottom=0.08)
    anim = FuncAnimation(fig, frame, frames=frames, interval=1000 / fps)
    if shutil.which("ffmpeg"):
        path, writer = out / "leg.mp4", FFMpegWriter(fps=fps)
    else:
        path, writer = out / "leg.gif", PillowWriter(fps=fps)
    anim.save(path, writer=writer, dpi=72)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------

@dataclass
class Analysis:
    out: Path
    rows: list[HopRow]
    segments: list[Segment]
    timing: Timing | None
    figures: list[str]
    notes: list[str]
    summary: str


def default_window(rows: Sequence[HopRow], d: RunData) -> tuple[float, float]:
    """WINDOW_HOPS hops from the middle of the run (from landing to landing), or the whole run
    when it has fewer; NaN without joint states (the leg figure and the animation need them)."""
    if len(rows) > WINDOW_HOPS + 1:
        start = min(len(rows) // 2, len(rows) - 1 - WINDOW_HOPS)
        return rows[start].t_landing_s - 0.05, rows[start + WINDOW_HOPS].t_landing_s - 0.05
    if not len(d.js_t):
        return math.nan, math.nan
    return float(d.js_t[0]), float(d.js_t[-1])


def analyze(bag: Path | str, out: Path | str | None = None, robot_params: Path | str | None = None,
            window: tuple[float, float] | None = None, animation: bool = False,
            fps: int = ANIMATION_FPS) -> Analysis:
    import matplotlib
    matplotlib.use("Agg")
    bag = Path(bag)
    out = Path(out) if out else bag.with_name(bag.name + "-analysis")
    params = load_parameters(robot_params or config_path("robot.yaml"))
    model = RobotModel.from_parameters(params)
    joints = tuple(str(j) for j in params["joints"])
    d = read_run(bag, joints)
    out.mkdir(parents=True, exist_ok=True)
    notes = list(d.notes)
    figures: list[str] = []
    for topic, need in (("/joint_states", "leg figure and timing"), ("/hop/hop_report", "per-hop table and summit "
                                                                                        "figure"),
                        ("/hop/current_cmd", "motor currents and command latency"), ("/hop/phase", "phase shading"),
                        ("/hop/sim/truth", "true summit heights (only the simulator has them)")):
        if not d.topics.get(topic):
            notes.append(f"no {topic} in the bag: no {need}")
    rows = hop_rows(d.reports, landings_from_truth(d.truths)) if d.reports else []
    segs = segments(rows, changes(d)) if rows else []
    summary = ""
    if rows:
        write_csv(out / "hops.csv", rows, segs)
        summary = format_table(rows) + "\n\n" + format_summary(segs)
        figure_summit(out / "summit.png", rows, d)
        figures.append("summit.png")
        if figure_speed(out / "speed.png", d):
            figures.append("speed.png")
    tm = None
    if len(d.js_t) > 1:
        figure_leg(out / "leg.png", d, model, window or default_window(rows, d))
        figures.append("leg.png")
        tm = timing(d)
        figure_timing(out / "timing.png", tm, model.control_period_s)
        figures.append("timing.png")
    if animation:
        view = view_params(params, model)
        if any(math.isfinite(r.get("speed_target_m_s", math.nan)) for r in d.reports):   # a run on a boom
            view = replace(view, planar=True)
        figures.append(animate(out, d, model, view, window or default_window(rows, d), fps).name)
    result = Analysis(out, rows, segs, tm, figures, notes, summary)
    (out / "report.md").write_text(markdown(bag, result, d))
    return result


def markdown(bag: Path, a: Analysis, d: RunData) -> str:
    lines = [f"# Hop run: `{bag.name}`", ""]
    span = f"{d.js_t[0]:.2f}-{d.js_t[-1]:.2f} s" if len(d.js_t) else "no joint states"
    lines += [f"Bag: `{bag}`; joint-state time {span}; {sum(d.topics.values())} messages on {len(d.topics)} "
              f"topics.", ""]
    if a.notes:
        lines += ["## Missing", ""] + [f"- {n}" for n in a.notes] + [""]
    if a.rows:
        lines += ["## Hops", "", f"{len(a.rows)} hops; per hop in [hops.csv](hops.csv). Settled: every hop from then "
                                 f"on "
                  f"within {TOLERANCE_M * 100:.0f} cm of the target (measured, and true where known).", "",
                  "| from [s] | change | hops | settled at hop | max abs error from hop "
                  f"{SETTLE_HOP}, measured / true [m] |", "|---:|---|---:|---:|---|"]
        for s in a.segments:
            meas, true = s.worst_after()
            lines.append(f"| {s.start_s:.2f} | {s.label} | {len(s.rows)} | {s.hops_to_settle() or '-'} | "
                         f"{meas:.4f} / {true:.4f} |")
        lines.append("")
    for name, title in (("summit.png", "Summit height against target (Fig. 10, 13)"),
                        ("speed.png", "Forward speed on the boom"),
                        ("leg.png", "Leg length, current, toe velocity and estimated ground force (Fig. 8, 11)"),
                        ("timing.png", "Timing as recorded"),
                        ("leg.gif", "The leg (from the joint states and the phases)"),
                        ("leg.mp4", "The leg (from the joint states and the phases)")):
        if name in a.figures:
            lines += [f"## {title}", "", f"![{title}]({name})", ""]
    if a.timing is not None:
        p, lat = a.timing.stats(a.timing.period_ms), a.timing.stats(a.timing.latency_ms)
        lines += ["| | n | p50 [ms] | p99 [ms] | max [ms] |", "|---|---:|---:|---:|---:|",
                  f"| joint-state period | {p['n']} | {p['p50']:.3f} | {p['p99']:.3f} | {p['max']:.3f} |",
                  f"| joint state -> command | {lat['n']} | {lat['p50']:.3f} | {lat['p99']:.3f} | {lat['max']:.3f} |",
                  "", "Receive times at the recorder (wall clock; in lockstep the joint-state period is the "
                  "simulator's pace, not 2 ms).", ""]
    return "\n".join(lines)


def parse_window(text: str) -> tuple[float, float] | None:
    if not text:
        return None
    try:
        t0, t1 = (float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--window wants T0,T1 in seconds, got {text!r}") from None
    if not t1 > t0:
        raise ValueError(f"--window: T1 must exceed T0, got {text!r}")
    return t0, t1


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hop-analyze", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="a rosbag2 bag folder (MCAP or sqlite3)")
    parser.add_argument("--out", default="", help="output folder (default BAG-analysis)")
    parser.add_argument("--robot-params", default="", help="the robot's geometry (default config/robot.yaml)")
    parser.add_argument("--window", default="", help="time span of the leg figure and the animation, T0,T1 [s]")
    parser.add_argument("--animate", action="store_true", help="write leg.gif (leg.mp4 with ffmpeg) of the window")
    parser.add_argument("--fps", type=int, default=ANIMATION_FPS, help="frames per second of --animate (real time)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if not 1 <= args.fps <= 100:
            raise ValueError(f"--fps must be 1-100, got {args.fps}")
        result = analyze(args.bag, args.out or None, args.robot_params or None, parse_window(args.window),
                         args.animate, args.fps)
    except (BagError, ValueError) as err:
        print(f"hop-analyze: {err}", file=sys.stderr)
        return 2
    for note in result.notes:
        print(f"note: {note}")
    if result.summary:
        print(result.summary)
    if result.timing is not None:
        for label, values in (("joint-state period", result.timing.period_ms),
                              ("joint state -> command", result.timing.latency_ms)):
            s = result.timing.stats(values)
            print(f"{label}: n {s['n']}, p50 {s['p50']:.3f} ms, p99 {s['p99']:.3f} ms, max {s['max']:.3f} ms")
    print(f"\nreport: {result.out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
