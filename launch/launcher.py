"""Process management for the plain-Python launchers (no `ros2 launch`).

Each node runs as its own process: `ros2 run <pkg> <exe>` where the `ros2` command exists, the
installed executable otherwise. ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST unless the user
set it. Ctrl-C (SIGINT) or SIGTERM to the launcher is forwarded to every node by PID; if a node dies,
the others are stopped and the launcher exits non-zero.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
STOP_GRACE_S = 5.0
POLL_S = 0.1
#: quiet(): the processes started so far use less than this share of one CPU together over a
#: window, or QUIET_MAX_S passed. Starting the loop's process while the others still import and
#: load (a second or two of CPU each on a 2-core machine) stalled its first cycles past the drives'
#: 100 ms heartbeat check.
QUIET_CPU = 0.5
QUIET_WINDOW_S = 0.3
QUIET_MAX_S = 20.0
#: --rt-priority: the share of the kernel's real-time budget (RT throttling) that the real-time
#: processes' mean CPU over the run must leave free; the kernel judges each period (1 s), the mean
#: hides a second of bursts
RT_MARGIN = 0.25
#: ... measured from this long after the last process started (its imports and configure are not the loop)
RT_WARMUP_S = 5.0
#: the share of the CPUs' time a hypervisor may take (steal) before the launcher warns that the
#: run's timing is the host's, not this machine's: on this project's 2-vCPU VM, 0.5 % idle and 18 %
#: while the robot path ran, with SYNCs of the drives' SCHED_FIFO 80 process taken 5-13 ms late
STEAL_WARN = 0.05


@dataclass
class Proc:
    name: str
    argv: list[str]
    main: bool = False            # the launcher ends when this one ends, with its exit code
    stop_last: bool = False       # stopped after all the others (the recorder: it sees their last messages)
    after_quiet: bool = False     # started once those before it have done their start-up work (quiet())
    realtime: bool = False        # runs at SCHED_FIFO (--rt-priority): its CPU is checked against the kernel's budget
    popen: subprocess.Popen | None = field(default=None, repr=False)


def params_files(spec: str) -> list[str]:
    """`--params-file` for each file of `base.yaml,overlay.yaml,...` (a ROS node takes several; the
    later wins), so a node of its own process gets what a composed one does."""
    from hop_vmc.config import parameter_files  # the one parser of base.yaml,overlay.yaml (a ValueError)

    return [arg for path in parameter_files(spec) for arg in ("--params-file", str(path))]


def executable(package: str, exe: str) -> list[str]:
    """The command that runs one node."""
    if shutil.which("ros2") and os.environ.get("AMENT_PREFIX_PATH"):
        return ["ros2", "run", package, exe]
    local = Path(sys.executable).parent / exe
    if local.exists():
        return [str(local)]
    found = shutil.which(exe)
    if found:
        return [found]
    raise SystemExit(f"launcher: cannot find the executable {exe!r} of {package} (run `make venv` or colcon build)")


def environment(domain_id: int | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def cpu_s(pid: int) -> float:
    """utime + stime of a process [s] (OSError when it is gone)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cpu_or_zero_s(pid: int) -> float:
    try:
        return cpu_s(pid)
    except OSError:   # it has ended: it takes no CPU
        return 0.0


def quiet(pids: list[int]) -> float:
    """Wait until the processes `pids` have done their start-up work (together under QUIET_CPU of
    a CPU over QUIET_WINDOW_S), at most QUIET_MAX_S; the seconds waited."""
    start = time.monotonic()
    if not pids or not Path("/proc/self/stat").exists():
        return 0.0
    while time.monotonic() - start < QUIET_MAX_S:
        before = sum(_cpu_or_zero_s(p) for p in pids)
        time.sleep(QUIET_WINDOW_S)
        if sum(_cpu_or_zero_s(p) for p in pids) - before < QUIET_CPU * QUIET_WINDOW_S:
            break
    return time.monotonic() - start


class Launcher:
    def __init__(self, procs: list[Proc], env: dict[str, str]) -> None:
        self.procs = procs
        self.env = env
        self._stopping = False

    def _signal(self, signum: int, frame: object) -> None:
        self._stopping = True

    def run(self, timeout_s: float | None = None) -> int:
        signal.signal(signal.SIGINT, self._signal)
        signal.signal(signal.SIGTERM, self._signal)
        for p in self.procs:
            if p.after_quiet and not self._stopping:
                waited = quiet([q.popen.pid for q in self.procs if q.popen is not None])
                print(f"launcher: the others started ({waited:.1f} s)", flush=True)
            # "{pid:NAME}" in a command: the PID of a process started before it (launch/stall.py's target)
            started = {q.name: str(q.popen.pid) for q in self.procs if q.popen is not None}
            argv = [started.get(a[5:-1], a) if a.startswith("{pid:") and a.endswith("}") else a for a in p.argv]
            # a session of its own: a terminal's Ctrl-C reaches the launcher only, which forwards it
            p.popen = subprocess.Popen(argv, env=self.env, start_new_session=True)
            print(f"launcher: started {p.name} (pid {p.popen.pid})", flush=True)
        code = 0
        start = time.monotonic()
        from hop_vmc.realtime import cpu_ticks

        ticks0 = cpu_ticks()
        rt = [p for p in self.procs if p.realtime and p.popen is not None]
        rt0: dict[str, float] | None = None   # their CPU at RT_WARMUP_S
        if rt:
            from hop_vmc.realtime import RT_PERIOD_FILE, RT_RUNTIME_FILE, rt_share_limit

            limit = rt_share_limit()
            print(f"launcher: real-time processes {', '.join(p.name for p in rt)}; the kernel lets them have "
                  f"{'an unknown share' if limit is None else f'{100.0 * limit:.0f} %'} of each of {os.cpu_count()} "
                  f"CPUs ({RT_RUNTIME_FILE} / {RT_PERIOD_FILE})", flush=True)
        try:
            while not self._stopping:
                for p in self.procs:
                    rc = p.popen.poll()
                    if rc is None:
                        continue
                    if p.main:
                        code = rc
                        if rc:
                            print(f"launcher: {p.name} exited with {rc}: the run ended before its time (see above "
                                  f"and its report)", file=sys.stderr, flush=True)
                    else:
                        print(f"launcher: {p.name} exited with {rc}; stopping the others", file=sys.stderr, flush=True)
                        code = rc or 1
                    self._stopping = True
                    break
                if timeout_s is not None and time.monotonic() - start > timeout_s:
                    print(f"launcher: time-out after {timeout_s:.0f} s", file=sys.stderr, flush=True)
                    code, self._stopping = 124, True
                if rt and rt0 is None and time.monotonic() - start >= RT_WARMUP_S:
                    rt0, rt_start = {p.name: _cpu_or_zero_s(p.popen.pid) for p in rt}, time.monotonic()
                if not self._stopping:
                    time.sleep(POLL_S)
            if rt0 is not None:
                self._rt_report(rt0, time.monotonic() - rt_start)
            self._machine_report(ticks0)
        finally:
            self.stop()
        return code

    def _rt_report(self, cpu0: dict[str, float], wall_s: float) -> None:
        """The real-time processes' CPU since they all ran, against the kernel's real-time budget."""
        from hop_vmc.realtime import rt_budget_verdict, rt_share_limit

        if wall_s <= 0.0:
            return
        procs = {p.name: p for p in self.procs}
        shares = {name: max(0.0, _cpu_or_zero_s(procs[name].popen.pid) - c0) / wall_s for name, c0 in cpu0.items()}
        fits, text = rt_budget_verdict(shares, rt_share_limit(), os.cpu_count() or 1, RT_MARGIN)
        print(f"launcher: {text}", file=sys.stdout if fits else sys.stderr, flush=True)

    @staticmethod
    def _machine_report(ticks0: tuple[int, ...] | None) -> None:
        """What the machine's CPUs did over the run, and a warning when the hypervisor took them."""
        from hop_vmc.realtime import cpu_shares, cpu_ticks

        shares = cpu_shares(ticks0, cpu_ticks())
        if shares is None:
            return
        text = (f"launcher: the {os.cpu_count()} CPUs over the run: {100.0 * shares['busy']:.0f} % busy, "
                f"{100.0 * shares['steal']:.1f} % stolen by the hypervisor (/proc/stat steal)")
        if shares["steal"] > STEAL_WARN:
            print(f"{text}: above {100.0 * STEAL_WARN:.0f} %, the run's timing (late cycles, late SYNCs, and the hops "
                  f"they spoil) is the host's, which no priority here gets back", file=sys.stderr, flush=True)
        else:
            print(text, flush=True)

    def stop(self) -> None:
        """SIGINT to every node still running (by PID), then SIGTERM, then SIGKILL."""
        alive = [p for p in self.procs if p.popen is not None and p.popen.poll() is None]
        # the main process first, so that it can write its report while the graph still runs; the
        # recorder last, so that the bag holds everything up to the nodes' shutdown messages
        for group in ([p for p in alive if p.main], [p for p in alive if not p.main and not p.stop_last],
                      [p for p in alive if p.stop_last]):
            for p in group:
                p.popen.send_signal(signal.SIGINT)
            for sig in (signal.SIGTERM, signal.SIGKILL):
                deadline = time.monotonic() + STOP_GRACE_S
                while time.monotonic() < deadline and any(p.popen.poll() is None for p in group):
                    time.sleep(0.05)
                for p in group:
                    if p.popen.poll() is None:
                        print(f"launcher: {p.name} did not stop, sending {sig.name}", file=sys.stderr, flush=True)
                        p.popen.send_signal(sig)
            for p in group:
                p.popen.wait()


def composed(command: list[str], nodes: list[tuple[str, list[str]]]) -> Proc:
    """The one process of a composed loop: `command` (its executable and parameter files) plus the
    `-p name:=value` items of each node's own command line, as `-p node:name:=value`."""
    argv = list(command)
    for node, items in nodes:
        argv += [x for i, a in enumerate(items) if a == "-p" for x in ("-p", f"{node}:{items[i + 1]}")]
    return Proc("loop", argv)


RECORDER_NODE = "hop_record"
SCENARIO_NODE = "hop_scenario"


def add_record_arguments(ap: Any) -> None:
    ap.add_argument("--record", metavar="DIR", default="",
                    help="record a rosbag2 bag (MCAP) of the run into a new timestamped folder in DIR")
    ap.add_argument("--record-storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (--record)")
    ap.add_argument("--analyze", action="store_true", help="after the run, hop-analyze the bag (--record)")
    ap.add_argument("--animate", action="store_true",
                    help="with --analyze: also an animation of the leg (hop-analyze --animate: leg.gif)")


def recorder(args: Any) -> tuple[Proc | None, Path | None]:
    """The hop-record process of --record DIR, and the bag it will write (DIR/hop_<time>)."""
    if args.animate and not args.analyze:
        raise ValueError("--animate needs --analyze")
    if not args.record:
        if args.analyze:
            raise ValueError("--analyze needs --record DIR")
        return None, None
    bag = Path(args.record) / time.strftime("hop_%Y%m%d_%H%M%S")
    suffix = 1
    while bag.exists():
        bag = bag.with_name(f"{bag.name.split('.')[0]}.{suffix}")
        suffix += 1
    bag.parent.mkdir(parents=True, exist_ok=True)
    argv = executable("hop_height", "hop-record") + ["--out", str(bag), "--storage", args.record_storage]
    return Proc("record", argv, stop_last=True), bag


def launch_main(prog: str, parse: Any, build: Any, argv: list[str] | None) -> int:
    """main() of a launcher script: parse, build the process list, run it; with --record, the
    recorder runs beside the nodes, and with --analyze the bag is analysed afterwards."""
    args = parse(sys.argv[1:] if argv is None else argv)
    try:
        rec, bag = recorder(args)
        procs = build(args, rec)
    except ValueError as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 2
    env = environment(args.domain_id)
    if rec is not None:
        procs = [rec] + procs
        print(f"launcher: recording into {bag}", flush=True)
    code = Launcher(procs, env).run(args.timeout)
    if bag is not None and args.analyze:
        if not (bag / "metadata.yaml").exists():
            print(f"launcher: the bag {bag} was not closed; see `hop-bag repair`", file=sys.stderr, flush=True)
            return code or 1
        analyzed = subprocess.run(executable("hop_height", "hop-analyze") + [str(bag)]
                                  + (["--animate"] if args.animate else []), env=env)
        code = code or analyzed.returncode
    return code
