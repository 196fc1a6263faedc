"""--rt-priority and the kernel's real-time budget: the share of each CPU that SCHED_FIFO threads may
take (RT throttling), read from /proc, the launcher's verdict on what its real-time processes took,
which processes launch/robot.py runs at real-time priority, and the CPU time a hypervisor stole."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from hop_vmc.realtime import cpu_shares, cpu_ticks, rt_budget_verdict, rt_share_limit

REPO = Path(__file__).resolve().parents[1]


def _files(tmp_path: Path, runtime: str, period: str = "1000000") -> tuple[str, str]:
    (tmp_path / "runtime").write_text(runtime + "\n")
    (tmp_path / "period").write_text(period + "\n")
    return str(tmp_path / "runtime"), str(tmp_path / "period")


def test_the_kernels_default_leaves_5_percent_of_each_cpu_to_normal_threads(tmp_path):
    assert rt_share_limit(*_files(tmp_path, "950000")) == pytest.approx(0.95)


def test_a_runtime_of_minus_one_is_no_limit_and_unreadable_files_are_unknown(tmp_path):
    assert rt_share_limit(*_files(tmp_path, "-1")) == 1.0
    assert rt_share_limit(str(tmp_path / "missing"), str(tmp_path / "missing")) is None
    assert rt_share_limit(*_files(tmp_path, "not a number")) is None


def _stat(tmp_path: Path, name: str, user: int, system: int, idle: int, iowait: int, steal: int) -> str:
    # proc(5): user nice system idle iowait irq softirq steal guest guest_nice, then one line per CPU
    path = tmp_path / name
    path.write_text(f"cpu  {user} 0 {system} {idle} {iowait} 0 0 {steal} 0 0\ncpu0 1 2 3 4 5 6 7 8 9 10\n")
    return str(path)


def test_the_cpu_shares_count_steal_apart_from_busy_and_idle(tmp_path):
    before = cpu_ticks(_stat(tmp_path, "a", 1000, 200, 5000, 100, 50))
    # 4000 ticks later: 1500 user, 300 system, 1400 idle, 100 iowait, 700 stolen
    after = cpu_ticks(_stat(tmp_path, "b", 2500, 500, 6400, 200, 750))
    shares = cpu_shares(before, after)
    assert shares == pytest.approx({"busy": 1800 / 4000, "idle": 1500 / 4000, "steal": 700 / 4000})
    assert sum(shares.values()) == pytest.approx(1.0)


def test_the_cpu_shares_are_unknown_without_proc_stat_or_time(tmp_path):
    assert cpu_ticks(str(tmp_path / "missing")) is None
    (tmp_path / "odd").write_text("intr 1 2 3\n")
    assert cpu_ticks(str(tmp_path / "odd")) is None
    same = cpu_ticks(_stat(tmp_path, "a", 1, 1, 1, 1, 1))
    assert cpu_shares(None, same) is None and cpu_shares(same, same) is None


def test_this_machines_proc_stat_reads_as_shares():
    before = cpu_ticks()
    sum(range(2_000_000))   # some CPU time passes
    after = cpu_ticks()
    shares = cpu_shares(before, after)
    if before is None or shares is None:   # no /proc (or no tick passed): nothing to read
        pytest.skip("no /proc/stat here, or no clock tick passed")
    assert all(0.0 <= v <= 1.0 for v in shares.values()) and sum(shares.values()) == pytest.approx(1.0)


def test_the_verdict_keeps_a_margin_of_the_budget_in_total_and_per_process():
    fits, text = rt_budget_verdict({"loop": 0.55, "drives": 0.30, "planner": 0.30}, 0.95, 2, 0.25)
    assert fits and "115 %" in text and "190 %" in text
    fits, text = rt_budget_verdict({"loop": 0.9, "drives": 0.6, "planner": 0.2}, 0.95, 2, 0.25)
    assert not fits and "throttle" in text                   # 170 % of 190 %: less than a quarter left
    fits, _ = rt_budget_verdict({"loop": 0.8}, 0.95, 2, 0.25)
    assert not fits                                          # one thread cannot spread over two CPUs
    fits, text = rt_budget_verdict({"loop": 0.8}, None, 2, 0.25)
    assert fits and "unknown" in text


@pytest.mark.parametrize("layout", ["loop", "composed", "separate"])
def test_robot_py_marks_what_it_runs_at_real_time_priority(layout):
    sys.path.insert(0, str(REPO / "launch"))
    try:
        import robot
        with_rt = robot.build(robot.parse(["--emulate", "--layout", layout, "--rt-priority", "50"]))
        without = robot.build(robot.parse(["--emulate", "--layout", layout]))
        none = robot.build(robot.parse(["--emulate", "--layout", layout, "--drives-rt-priority", "0"]))
    finally:
        sys.path.remove(str(REPO / "launch"))
    for procs in (with_rt, without, none):
        assert {p.name for p in procs if p.realtime} == {p.name for p in procs if "--rt-priority" in p.argv}
    assert "drives" in {p.name for p in with_rt if p.realtime} and not any(p.realtime for p in none)
    assert not any(p.realtime for p in with_rt if p.name == "scenario")
    # the stand-in for hardware at real time by default, above the loop's priority; the robot stack not
    assert {p.name for p in without if p.realtime} == {"drives"}
    drives = next(p for p in without if p.name == "drives").argv
    assert drives[drives.index("--rt-priority") + 1] == str(robot.DRIVES_RT_PRIORITY) and robot.DRIVES_RT_PRIORITY > 50
