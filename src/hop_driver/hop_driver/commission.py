"""hop-commission (also `ros2 run hop_driver commission`): the first power-up of the leg's drives,
step by step. Finds the drives (an SDO to every node ID), reads what they are and checks it against
driver.yaml and robot.yaml; has the operator turn each joint by hand and hold the reference pose;
steps a small current per joint with the leg in the air; checks that the drives stop by themselves
without our heartbeat. Writes overlays and report.md, never config/ (hop_driver.commission_checks
judges; docs/commissioning.md says what is left to the operator).
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence

import canopen
import numpy as np
import yaml

from hop_driver.commission_checks import (
    Check,
    DriveInfo,
    JointFit,
    Learnt,
    Status,
    fit_joint,
    identity_checks,
    move_checks,
    offset_checks,
)
from hop_driver.master import (
    DriveError,
    DriverConfig,
    ElmoMaster,
    Reading,
    disable_controlwords,
    enable_controlwords,
    fault_reset_controlwords,
    receive_filters,
)
from hop_driver.parameters import SPECS
from hop_driver.protocol import EMCY_HEARTBEAT, FAULT_STATES, Cob, Obj, State, decode_emcy
from hop_driver.safety import SAFETY, SafetyParams
from hop_vmc.config import config_path, load_parameters
from hop_vmc.parameters import Binding, tuple_of

SCAN_WAIT_S = 0.3            # answers to the scan's SDO requests come within this
READOUT_PERIOD_S = 0.25      # the live readout while the operator turns a joint
LATE_INTERVALS = 1.5         # a sample interval longer than this many periods is left out of the step fit
SETTINGS = Binding(SPECS, {
    "move_rad": ("commission.move_rad", float),
    "reference_pose_rad": ("commission.reference_pose_rad", tuple_of(float)),
    "step_current_a": ("commission.step_current_a", tuple_of(float)),
    "step_s": ("commission.step_s", float),
    "current_limit_a": ("commission.current_limit_a", float),
    "scale_tolerance": ("commission.scale_tolerance", float),
    "offset_tolerance_rad": ("commission.offset_tolerance_rad", float),
    "fit_min_r_squared": ("commission.fit_min_r_squared", float),
    "supervision_margin_ms": ("commission.supervision_margin_ms", float),
})


@dataclass(frozen=True)
class Settings:
    move_rad: float = SETTINGS.default("move_rad")
    reference_pose_rad: tuple[float, ...] = SETTINGS.default("reference_pose_rad")
    step_current_a: tuple[float, ...] = SETTINGS.default("step_current_a")
    step_s: float = SETTINGS.default("step_s")
    current_limit_a: float = SETTINGS.default("current_limit_a")
    scale_tolerance: float = SETTINGS.default("scale_tolerance")
    offset_tolerance_rad: float = SETTINGS.default("offset_tolerance_rad")
    fit_min_r_squared: float = SETTINGS.default("fit_min_r_squared")
    supervision_margin_ms: float = SETTINGS.default("supervision_margin_ms")

    def __post_init__(self) -> None:
        SETTINGS.check(self)


class Hands(Protocol):
    """What the operator does; each call returns once it is done. `readout()` says what the
    drives' encoders read now."""

    def move(self, joint: int, name: str, angle_rad: float, readout: Callable[[], str]) -> None: ...

    def hold(self, pose_rad: Sequence[float], readout: Callable[[], str]) -> None: ...

    def in_the_air(self) -> None: ...


class OperatorHands:
    """The operator at the keyboard, with a live readout of the encoders while they turn a joint."""

    def _wait(self, text: str, readout: Callable[[], str] | None) -> None:
        done = threading.Event()
        shower = None
        if readout is not None:
            def show() -> None:
                while not done.wait(READOUT_PERIOD_S):
                    print(f"\r  {readout()}   ", end="", flush=True)
            shower = threading.Thread(target=show, daemon=True)
            shower.start()
        try:
            input(f"{text}\n  press Enter when done ")
        finally:
            done.set()
            if shower is not None:   # its SDO transfer ends before the caller starts its own
                shower.join()
            print()

    def move(self, joint: int, name: str, angle_rad: float, readout: Callable[[], str]) -> None:
        self._wait(f"Turn {name} alone by {angle_rad:+.3f} rad ({math.degrees(angle_rad):+.1f} deg) in its positive "
                   "direction (docs/model.md's frame), the other joint held still.", readout)

    def hold(self, pose_rad: Sequence[float], readout: Callable[[], str]) -> None:
        self._wait(f"Hold the leg at the reference pose {[round(q, 4) for q in pose_rad]} rad (the jig).", readout)

    def in_the_air(self) -> None:
        self._wait("Let the leg hang in the air, free to swing: a small current step per joint comes next.", None)


@dataclass
class Result:
    checks: list[Check] = field(default_factory=list)
    infos: dict[int, DriveInfo] = field(default_factory=dict)
    found: list[int] = field(default_factory=list)
    learnt: Learnt | None = None
    fits: list[JointFit] = field(default_factory=list)
    #: the joints' friction for robot.yaml's actuator (the mean of the fits), when every fit is good
    actuator_fit: dict[str, float] | None = None

    @property
    def failed(self) -> bool:
        return any(c.status is Status.FAIL for c in self.checks)


def _upload(network: canopen.Network, node_id: int, index: int, sub: int, fmt: str | None) -> Any:
    """One SDO upload (None: refused or not answered); fmt None: a string."""
    node = network.nodes.get(node_id) or network.add_node(canopen.RemoteNode(node_id, canopen.ObjectDictionary()))
    try:
        raw = node.sdo.upload(index, sub)
    except (canopen.SdoAbortedError, canopen.SdoCommunicationError):
        return None
    if fmt is None:
        return raw.decode("latin-1").rstrip("\0")
    return struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0] if len(raw) >= struct.calcsize(fmt) else None


def read_info(network: canopen.Network, node_id: int) -> DriveInfo:
    u32, u16 = "<I", "<H"
    return DriveInfo(node_id, *(_upload(network, node_id, 0x1018, s, u32) for s in (1, 2, 3, 4)),
                     _upload(network, node_id, 0x1008, 0, None), _upload(network, node_id, 0x100A, 0, None),
                     _upload(network, node_id, Obj.SUPPORTED_MODES, 0, u32),
                     _upload(network, node_id, Obj.MOTOR_RATED_CURRENT, 0, u32),
                     _upload(network, node_id, Obj.MOTOR_RATED_TORQUE, 0, u32),
                     _upload(network, node_id, Obj.MAX_TORQUE, 0, u16),
                     _upload(network, node_id, Obj.MAX_CURRENT, 0, u16))


class Commissioner:
    """The steps in order against the drives on the bus `config` names (or `bus`, a factory as
    ElmoMaster takes it); `log` gets a line per step."""

    def __init__(self, config: DriverConfig, safety: SafetyParams, settings: Settings, hands: Hands,
                 bus: Callable[[DriverConfig], Any] | None = None, log: Callable[[str], None] = print) -> None:
        self.config, self.safety, self.settings, self.hands = config, safety, settings, hands
        self._bus, self.log = bus, log
        self.result = Result()

    def _check(self, checks: Sequence[Check]) -> None:
        for c in checks:
            self.result.checks.append(c)
            self.log(f"  {c.status.value} {c.what}" + (f"\n       fix: {c.fix}" if c.fix else ""))

    def run(self, enabled_steps: bool = True) -> Result:
        master = ElmoMaster(self.config, self._bus)
        master.open()
        try:
            self.log("1. the drives on the bus")
            if not self._identify(master) or not self._hands(master):
                return self.result
        finally:
            master.close()
        if enabled_steps:
            self._enabled_steps(self._learnt_config())
        return self.result

    def _identify(self, master: ElmoMaster) -> bool:
        network = master.network
        assert network is not None and master.bus is not None
        master.bus.set_filters(None)   # every node's answer, not only the configured drives'
        network.scanner.reset()
        network.scanner.search()
        time.sleep(SCAN_WAIT_S)
        found = sorted(set(network.scanner.nodes) - {self.config.master_node_id})
        self.result.found = found
        self.result.infos = {n: read_info(network, n) for n in found}
        master.bus.set_filters(receive_filters(self.config.node_ids))
        self._check(identity_checks(found, self.result.infos, self.config, self.safety.max_current_a,
                                    self.settings.scale_tolerance))
        return all(n in found for n in self.config.node_ids)

    def _counts(self, master: ElmoMaster) -> dict[int, int]:
        assert master.network is not None
        return {n: _upload(master.network, n, Obj.POSITION_ACTUAL, 0, "<i") or 0 for n in self.config.node_ids}

    def _hands(self, master: ElmoMaster) -> bool:
        """2. the joints turned by hand (drives disabled) and the reference pose."""
        c, s = self.config, self.settings
        self.log("2. by hand, the drives disabled")

        def readout() -> str:
            return ", ".join(f"drive {n}: {v} counts" for n, v in self._counts(master).items())

        found = []
        for j, name in enumerate(c.joints):
            before = self._counts(master)
            self.hands.move(j, name, s.move_rad, readout)
            after = self._counts(master)
            checks, seen = move_checks(j, s.move_rad, {n: after[n] - before[n] for n in after}, c, s.scale_tolerance)
            self._check(checks)
            if seen is None:
                return False
            found.append(seen)
        if len({n for n, _, _ in found}) != len(found):
            self._check([Check("hand", Status.FAIL, "both joints moved the same drive", "turn one joint at a time")])
            return False
        learnt = Learnt([n for n, _, _ in found], [p for _, p, _ in found], [r for _, _, r in found])
        self.hands.hold(s.reference_pose_rad, readout)
        counts = self._counts(master)
        checks, learnt.zero_offsets_rad = offset_checks(s.reference_pose_rad, [counts[n] for n in learnt.node_ids],
                                                        learnt, c, s.offset_tolerance_rad)
        self._check(checks)
        self.result.learnt = learnt
        return True

    def _learnt_config(self) -> DriverConfig:
        """The driver's configuration with what the hand moves showed: the rest runs on it."""
        learnt = self.result.learnt
        assert learnt is not None
        per_rev = learnt.encoder_counts_per_rev
        if abs(learnt.counts_per_rev[0] - learnt.counts_per_rev[1]) > self.settings.scale_tolerance * per_rev:
            self._check([Check("hand", Status.WARN, f"the joints' encoder scales differ: {learnt.counts_per_rev}",
                               "one drives.encoder_counts_per_rev serves both: check the gear ratios")])
        return replace(self.config, node_ids=tuple(learnt.node_ids), polarity=tuple(learnt.polarity),
                       encoder_counts_per_rev=per_rev, zero_offsets_rad=tuple(learnt.zero_offsets_rad))

    def _enabled_steps(self, config: DriverConfig) -> None:
        """3. configured as the driver does, enabled at a low current: supervision read back, a
        current step per joint, our heartbeat stopped; then reset."""
        self.log("3. enabled at a low current, the leg in the air")
        master = ElmoMaster(config, self._bus)
        master.open()
        try:
            try:
                master.configure()
            except DriveError as err:
                self._check([Check("configure", Status.FAIL, f"configuring as the driver does failed: {err}",
                                   "a refused write names its object: allow it on the drive (its setup tool) or "
                                   "find the drive's own way to the same setting (docs/commissioning.md)")])
                return
            self._check(self._readback(master))
            self.hands.in_the_air()
            if not self._enable(master):
                return
            for j in range(len(config.node_ids)):
                self._step(master, j)
            self._actuator_fit(len(config.node_ids))
            self._supervision(master)
        finally:
            master.close()

    def _readback(self, master: ElmoMaster) -> list[Check]:
        c, out = master.config, []
        assert master.network is not None
        want_1016 = (c.master_node_id << 16) | c.consumer_heartbeat_ms
        for n in c.node_ids:
            got = (_upload(master.network, n, Obj.CONSUMER_HEARTBEAT, 1, "<I"),
                   _upload(master.network, n, Obj.ABORT_CONNECTION, 0, "<h"))
            ok = got == (want_1016, c.abort_connection_option)
            out.append(Check("supervision", Status.PASS if ok else Status.FAIL,
                             f"drive {n}: 0x1016:1 = {got[0] if got[0] is None else hex(got[0])} (want "
                             f"{hex(want_1016)}), 0x6007 = {got[1]} (want {c.abort_connection_option})",
                             "" if ok else "the drive did not keep what the driver wrote: check its setup tool"))
        return out

    def _cycles(self, master: ElmoMaster, count: int, command: Callable[[int, Reading], tuple[list[float], list[int]]],
                until: Callable[[Reading], bool] | None = None) -> list[Reading]:
        """`count` cycles on the control period's grid (or until `until`): the reading before each."""
        period, out = master.config.cycle_period_s, []
        deadline = time.monotonic()
        for k in range(count):
            reading = master.reading()
            out.append(reading)
            if until is not None and until(reading):
                break
            current, controlwords = command(k, reading)
            limit = min(self.settings.current_limit_a, self.safety.max_current_a)
            master.cycle([max(-limit, min(limit, i)) for i in current], controlwords)
            deadline += period
            time.sleep(max(0.0, deadline - time.monotonic()))
        return out

    def _enable(self, master: ElmoMaster) -> bool:
        n, period = len(master.config.node_ids), master.config.cycle_period_s
        steps = self._cycles(master, int(master.config.enable_timeout_s / period) + 2,
                             lambda k, r: ([0.0] * n, enable_controlwords(r.states)),
                             until=lambda r: all(s is State.OPERATION_ENABLED for s in r.states))
        states = steps[-1].states
        ok = all(s is State.OPERATION_ENABLED for s in states)
        self._check([Check("enable", Status.PASS if ok else Status.FAIL,
                           f"enable: {[s.value for s in states]} after {len(steps)} cycles",
                           "" if ok else "read 0x603F (the error code) of the drive that did not enable")])
        return ok

    def _step(self, master: ElmoMaster, j: int, repeated: str = "") -> None:
        """One joint's current step and its fit. A drive that left operation enabled during it (its
        consumer heartbeat timed out: this process stalled, a loaded laptop) applied no step: the
        drives are reset and enabled again and the step repeated once, said in its check."""
        c, s = master.config, self.settings
        n, period = len(c.node_ids), c.cycle_period_s
        on = int(round(s.step_s / period))
        step_a = s.step_current_a[j]

        def command(k: int, r: Reading) -> tuple[list[float], list[int]]:
            current = [0.0] * n
            current[j] = step_a if k < on else 0.0
            return current, enable_controlwords(r.states)

        rows: list[Reading] = []   # every complete sample, on the receive thread: none lost to a late cycle
        master.on_sample = rows.append
        try:
            self._cycles(master, 2 * on, command)
        finally:
            master.on_sample = None
        rows = [r for r in rows if math.isfinite(r.sample_time_s)]
        left = next((r.states for r in rows if any(st is not State.OPERATION_ENABLED for st in r.states)), None)
        if left is not None:
            what = f"a drive left operation enabled during the step ({[st.value for st in left]})"
            if not repeated and self._reenable(master):
                return self._step(master, j, f" (repeated: {what})")
            self._check([Check("step", Status.FAIL, f"{c.joints[j]}: {what}",
                               "the drives stop when the master's heartbeat or set points stop: run the tool "
                               "where nothing else loads the machine, check the bus (candump)")])
            return
        if len(rows) < on:
            self._check([Check("step", Status.FAIL, f"{c.joints[j]}: {len(rows)} samples in {2 * on} cycles",
                               "the drives' TPDOs do not come at every SYNC: check the bus load and wiring")])
            return
        t = np.array([r.sample_time_s for r in rows])
        q = np.array([r.q_rad[j] for r in rows])
        qd = np.array([r.qd_rad_s[j] for r in rows])
        torque = np.array([r.current_a[j] for r in rows]) * c.torque_constant_nm_per_a * c.gear_ratio
        name = c.joints[j]
        moved = float(q[:on].max() - q[0]) if step_a > 0 else float(q[:on].min() - q[0])
        if moved * step_a <= 0.0 or abs(moved) < 1e-3:
            self._check([Check("step", Status.FAIL, f"{name}: {step_a:+.1f} A moved it {moved:+.4f} rad: the torque "
                               "acts against the encoder (or not at all)",
                               "check the motor phases and the drive's polarity setting (0x607E) against "
                               "its encoder; drives.polarity serves both")])
            return
        fit = fit_joint(t, q, qd, torque, np.array([r.sample_sync for r in rows]), LATE_INTERVALS * period)
        self.result.fits.append(fit)
        good = fit.r_squared >= s.fit_min_r_squared
        self._check([Check("step", Status.PASS if good else Status.WARN,
                           f"{name}: {step_a:+.1f} A moved it {moved:+.4f} rad; fit J {fit.inertia_kgm2:.4f} kg m^2, "
                           f"B {fit.viscous_nms_per_rad:.3f} N m s/rad, S {fit.static_nm:.3f} N m, "
                           f"K {fit.stiffness_nm_per_rad:.2f} N m/rad (R^2 {fit.r_squared:.3f}, {fit.samples} "
                           f"samples){repeated}",
                           "" if good else "the fit is poor: a longer commission.step_s or a larger step current")])

    def _actuator_fit(self, joints: int) -> None:
        """robot.yaml's joint friction from the steps: the fits' mean, when every joint's is good."""
        fits = self.result.fits
        if len(fits) == joints and all(f.r_squared >= self.settings.fit_min_r_squared for f in fits):
            self.result.actuator_fit = {
                "viscous_friction_nms_per_rad": round(float(np.mean([f.viscous_nms_per_rad for f in fits])), 4),
                "static_friction_nm": round(float(np.mean([f.static_nm for f in fits])), 4)}

    def _reenable(self, master: ElmoMaster) -> bool:
        """Faults reset as after the supervision check, then enabled again."""
        self._fault_reset_cycles(master)
        master.pop_emcy()
        return self._enable(master)

    def _supervision(self, master: ElmoMaster) -> None:
        """Our heartbeat and SYNC stop: each drive must report 0x8130 within its consumer time,
        counted on the bus's clock (the frames' time stamps), not by when this process looked."""
        c = master.config
        assert master.network is not None
        n, every = len(c.node_ids), master.heartbeat_every
        seen: dict[int, float] = {}

        def on_emcy(can_id: int, data: bytearray, timestamp: float) -> None:
            if decode_emcy(bytes(data)).error_code == EMCY_HEARTBEAT:
                seen.setdefault(can_id - Cob.EMCY, timestamp or time.time())

        for node_id in c.node_ids:
            master.network.subscribe(Cob.EMCY + node_id, on_emcy)
        sent = [0.0]

        def command(k: int, r: Reading) -> tuple[list[float], list[int]]:
            if master.cycles % every == 0:   # this cycle sends our heartbeat
                sent[0] = time.time()
            return [0.0] * n, enable_controlwords(r.states)

        self._cycles(master, 4 * every, command, until=lambda r: master.cycles % every == 1)
        last_heartbeat = sent[0] or time.time()
        end = time.monotonic() + 3.0 * c.consumer_heartbeat_ms / 1000.0 + 0.1
        while time.monotonic() < end and len(seen) < n:
            time.sleep(0.005)
        for node_id in c.node_ids:
            ms = (seen[node_id] - last_heartbeat) * 1000.0 if node_id in seen else None
            ok = ms is not None and ms <= c.consumer_heartbeat_ms + self.settings.supervision_margin_ms
            self._check([Check("supervision", Status.PASS if ok else Status.FAIL,
                               f"drive {node_id}: " + (f"stopped by itself {ms:.0f} ms after our last heartbeat "
                                                       f"(0x1016: {c.consumer_heartbeat_ms} ms)" if ms is not None
                                                       else "did not report our heartbeat missing (EMCY 0x8130)"),
                               "" if ok else "the drive's heartbeat consumer (0x1016) or its reaction (0x6007) does "
                               "not work: never run the leg so")])
        master.pop_emcy()
        self._reset(master)

    def _fault_reset_cycles(self, master: ElmoMaster) -> None:
        """The drives' fault reset (DS402 transition 15) over a fixed number of cycles: the readings
        before the first new SYNC are from before the silence."""
        n, period = len(master.config.node_ids), master.config.cycle_period_s
        self._cycles(master, int(master.config.fault_reset_timeout_s / period) + 5,
                     lambda k, r: ([0.0] * n, fault_reset_controlwords(k, r.states)))

    def _reset(self, master: ElmoMaster) -> None:
        n = len(master.config.node_ids)
        self._fault_reset_cycles(master)
        rows = self._cycles(master, 5, lambda k, r: ([0.0] * n, disable_controlwords(n)))
        states = rows[-1].states
        ok = not any(s in FAULT_STATES for s in states)
        self._check([Check("supervision", Status.PASS if ok else Status.FAIL,
                           f"fault reset: {[s.value for s in states]}", "" if ok else "power-cycle the drives")])


def outside_config(out: Path) -> Path:
    """`out`, resolved; ValueError if it is the project's config/ directory or inside it."""
    config_dir = config_path("driver.yaml").parent.resolve()
    out = Path(out).resolve()
    if out == config_dir or config_dir in out.parents:
        raise ValueError(f"hop-commission writes overlays, never into {config_dir}: give another --out")
    return out


def _overlay(section: Mapping[str, Any], note: str) -> str:
    return f"# {note}\n" + yaml.safe_dump({"/**": {"ros__parameters": dict(section)}}, sort_keys=False,
                                          default_flow_style=None)


def write_outputs(out: Path, result: Result, command: str) -> list[Path]:
    """driver_overlay.yaml, robot_overlay.yaml (when both fits are good) and report.md in `out`,
    which may not be the project's config/ directory."""
    out = outside_config(out)
    out.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    note = f"hop-commission, {stamp}: {command}"
    written = []
    if result.learnt is not None:
        lt = result.learnt
        drives = {"node_ids": lt.node_ids, "polarity": lt.polarity,
                  "encoder_counts_per_rev": lt.encoder_counts_per_rev,
                  "zero_offsets_rad": [round(x, 5) for x in lt.zero_offsets_rad]}
        path = out / "driver_overlay.yaml"
        path.write_text(_overlay({"drives": drives}, f"{note}\n# use as --driver-params config/driver.yaml,{path}"))
        written.append(path)
    if result.actuator_fit is not None:
        path = out / "robot_overlay.yaml"
        path.write_text(_overlay({"actuator": result.actuator_fit}, note + "\n# the joints' friction from the current "
                                                                             "steps"))
        written.append(path)
    path = out / "report.md"
    path.write_text(report_markdown(result, note))
    return written + [path]


def report_markdown(result: Result, note: str) -> str:
    lines = ["# Commissioning report", "", note, "", "| step | result | what | fix |", "|---|---|---|---|"]
    lines += [f"| {c.step} | {c.status.value} | {c.what} | {c.fix} |" for c in result.checks]
    lines += ["", f"Drives found: {result.found}", ""]
    for info in result.infos.values():
        lines.append(f"- {info}")
    if result.learnt is not None:
        lines += ["", f"Learnt: {result.learnt}"]
    fails = sum(c.status is Status.FAIL for c in result.checks)
    lines += ["", f"{fails} FAIL, {sum(c.status is Status.WARN for c in result.checks)} WARN."]
    return "\n".join(lines) + "\n"


def settings_from(values: Mapping[str, Any]) -> tuple[DriverConfig, SafetyParams, Settings]:
    return (DriverConfig.from_parameters(values), SafetyParams(**SAFETY.read(values)),
            Settings(**SETTINGS.read(values)))


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="hop-commission", description=__doc__.splitlines()[0])
    ap.add_argument("--robot-params", default=str(config_path("robot.yaml")))
    ap.add_argument("--driver-params", default=str(config_path("driver.yaml")))
    ap.add_argument("--interface", help="python-can interface (default: driver.yaml's can.interface)")
    ap.add_argument("--channel", help="CAN channel (default: driver.yaml's can.channel)")
    ap.add_argument("--out", help="where the overlays and report.md go (default: build/commission/<date>)")
    ap.add_argument("--no-current", action="store_true", help="stop after the hand moves: never enable the drives")
    return ap.parse_args(sys.argv[1:] if argv is None else argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = _arguments(argv)
    try:
        config, safety, settings = settings_from(load_parameters(f"{args.robot_params},{args.driver_params}",
                                                                 "hop_driver"))
        config = replace(config, interface=args.interface or config.interface, channel=args.channel or config.channel)
        out = outside_config(Path(args.out or Path("build") / "commission" / datetime.now().strftime("%Y%m%d_%H%M%S")))
        result = Commissioner(config, safety, settings, OperatorHands()).run(enabled_steps=not args.no_current)
        paths = write_outputs(out, result, " ".join(["hop-commission", *(argv or sys.argv[1:])]))
    except (DriveError, ValueError, OSError, KeyError) as err:
        print(f"hop-commission: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, EOFError):
        print("\nhop-commission: stopped by the operator; the drives are left disabled", file=sys.stderr)
        return 2
    for p in paths:
        print(f"wrote {p}")
    return 1 if result.failed else 0


if __name__ == "__main__":
    sys.exit(main())
