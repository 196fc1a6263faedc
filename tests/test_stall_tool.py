"""launch/stall.py (stalls on demand): it stops the processes it is given by PID and always continues
them, also when it is stopped itself in the middle of a stall."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STALL = REPO / "launch" / "stall.py"


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]


def _wait_for(pred, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return False


def test_a_stopped_stall_tool_continues_what_it_stopped(tmp_path):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    tool = None
    try:
        tool = subprocess.Popen([sys.executable, str(STALL), "--pid", str(child.pid), "--ms", "20000",
                                 "--start-s", "0", "--log", str(tmp_path / "stalls.log")])
        assert _wait_for(lambda: _state(child.pid) == "T"), "the child was never stopped"
        tool.send_signal(signal.SIGINT)   # in the middle of a 20 s stall: it ends now, the child continued
        tool.wait(timeout=10)
        assert tool.returncode == 0 and _state(child.pid) != "T"
    finally:
        for p in (tool, child):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()


def test_stalls_are_seeded_and_logged(tmp_path):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        logs = []
        for run in range(2):
            log = tmp_path / f"stalls{run}.log"
            subprocess.run([sys.executable, str(STALL), "--pid", str(child.pid), "--ms", "5-15",
                            "--every-s", "0.05-0.1", "--start-s", "0", "--duration", "0.6", "--seed", "7",
                            "--log", str(log)], check=True, timeout=60)
            logs.append([line.split()[2] for line in log.read_text().splitlines()])   # the lengths [ms]
            assert _state(child.pid) != "T"
        n = min(len(logs[0]), len(logs[1]))
        assert n >= 2 and logs[0][:n] == logs[1][:n]
        assert all(5.0 <= float(v) <= 15.0 for v in logs[0])
    finally:
        child.kill()
        child.wait()


def test_the_machine_probe_watches_every_cpu_and_merges_on_one_clock(tmp_path):
    """bench/hiccups.py: one pinned probe per CPU (a VM's host can stop one virtual CPU while the
    other runs on), their gaps rebased onto the parent's start and in time order, each with its CPU;
    the whole tool ends on SIGINT and writes what it saw."""
    sys.path.insert(0, str(REPO / "bench"))
    from hiccups import merged

    parts = [{"seconds": 2.0, "start_time_s": 100.5, "gaps": [[1.0, 12.0, 1]], "real_time": True, "cpus": [1]},
             {"seconds": 2.1, "start_time_s": 100.2, "gaps": [[0.5, 30.0, 0], [1.5, 11.0, 0]], "real_time": True,
              "cpus": [0]}]
    out = merged(parts, 100.0, 10.0)
    assert out["gaps"] == [[0.7, 30.0, 0], [1.5, 12.0, 1], [1.7, 11.0, 0]]
    assert out["cpus"] == [0, 1] and out["max_ms"] == 30.0 and out["seconds"] == 2.1 and out["real_time"]
    assert not merged([], 0.0, 10.0)["real_time"]

    path = tmp_path / "hiccups.json"
    probe = subprocess.Popen([sys.executable, str(REPO / "bench" / "hiccups.py"), "--out", str(path)])
    try:
        time.sleep(1.0)
    finally:
        probe.send_signal(signal.SIGINT)
        try:
            probe.wait(20.0)
        except subprocess.TimeoutExpired:   # ours, by PID (its probes end once it is gone)
            probe.kill()
            probe.wait()
    result = json.loads(path.read_text())
    assert result["cpus"] == sorted(os.sched_getaffinity(0))
    assert all(len(g) == 3 and g[2] in result["cpus"] for g in result["gaps"])
