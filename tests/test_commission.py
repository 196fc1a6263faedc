"""hop-commission against the emulated drives on a hop_unix bus of their own (real time, their own
clock): the correct setup without an alarm and with its values learnt back, each mistake of a
robot's setup named with its fix and nothing else, the overlays it writes; its judging core on
synthetic data."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml

from hop_driver.commission import write_outputs
from hop_driver.commission_checks import Status, fit_joint, move_checks
from hop_driver.master import DriverConfig
from hop_sim.commission_stand import MISTAKES, commission
from hop_sim.emulated_bus import emulator_defaults
from hop_vmc.config import config_path, load_parameters

PARAMS = f"{config_path('robot.yaml')},{config_path('driver.yaml')}"
#: per mistake: the step of the one failing kind and words its text and fix must hold
EXPECTED = {
    "swapped_node_ids": ("hand", "node IDs are swapped", "drives.node_ids"),
    "flipped_polarity": ("hand", "polarity is -1", "drives.polarity[0]: -1"),
    "encoder_counts_x4": ("hand", "65536 counts per motor turn", "encoder_counts_per_rev: 65536"),
    "zero_offset": ("zero", "zero offset +0.3000", "zero_offsets_rad[0]: 0.3000"),
    "rated_current": ("ratings", "0x6075 rated current 12.000 A", "actuator.rated_current_a: 12"),
    "max_torque_low": ("limits", "22.5 A by 0x6072", "safety.max_current_a: 22.5"),
    "no_cst": ("modes", "mode 10", "enable CST"),
    "refused_1016": ("configure", "0x1016:1 refused", "allow it on the drive"),
}


def _config() -> DriverConfig:
    return DriverConfig.from_parameters(load_parameters(PARAMS, "hop_driver"))


def test_the_correct_setup_passes_every_check_and_is_learnt_back():
    """No WARN, no FAIL; the node IDs, polarity, encoder scale and zero offsets read back as
    driver.yaml has them; the current steps recover the emulated joint (emulated_drives.yaml);
    both drives stop by themselves within their consumer time once our heartbeat stops."""
    result = commission("none", PARAMS, log=lambda s: None)
    assert [c for c in result.checks if c.status is not Status.PASS] == []
    config = _config()
    lt = result.learnt
    assert lt.node_ids == list(config.node_ids) and lt.polarity == list(config.polarity)
    assert lt.counts_per_rev == pytest.approx([config.encoder_counts_per_rev] * 2, rel=1e-3)
    assert lt.zero_offsets_rad == pytest.approx(list(config.zero_offsets_rad), abs=1e-3)
    joint = emulator_defaults().motor
    assert len(result.fits) == 2
    for fit in result.fits:
        assert fit.inertia_kgm2 == pytest.approx(joint["inertia_kgm2"], rel=0.15)
        assert fit.viscous_nms_per_rad == pytest.approx(joint["viscous_nms_per_rad"], rel=0.2)
        assert fit.static_nm == pytest.approx(joint["static_nm"], rel=0.15)
        assert fit.stiffness_nm_per_rad == pytest.approx(joint["load_stiffness_nm_per_rad"], rel=0.1)
    stops = [c for c in result.checks if "stopped by itself" in c.what]
    assert len(stops) == 2


def test_a_master_that_stalls_in_a_step_repeats_it_and_blames_nothing(monkeypatch):
    """This process stops for 1 s in the middle of joint 1's current step (a loaded machine: once
    in the suite it stopped for 0.35 s): both drives fault by themselves (no heartbeat), so that
    step moved nothing. The tool resets and enables them and repeats the step, says so, and learns
    the joint as without the stall; no polarity blamed."""
    from hop_driver.commission import Commissioner

    cycles, stalled = Commissioner._cycles, []

    def stalling(self, master, count, command, until=None):
        def late(k, r):
            if k == 20 and not stalled and getattr(master, "on_sample", None) is not None:
                stalled.append(True)
                time.sleep(1.0)
            return command(k, r)
        return cycles(self, master, count, late, until)

    monkeypatch.setattr(Commissioner, "_cycles", stalling)
    result = commission("none", PARAMS, log=lambda s: None)
    assert stalled
    assert [c for c in result.checks if c.status is not Status.PASS] == []
    steps = [c.what for c in result.checks if c.step == "step"]
    assert len(steps) == 2 and "repeated: a drive left operation enabled" in steps[0], steps
    joint = emulator_defaults().motor
    assert result.fits[0].inertia_kgm2 == pytest.approx(joint["inertia_kgm2"], rel=0.15)


@pytest.mark.parametrize("mistake", sorted(EXPECTED))
def test_each_mistake_is_named_with_its_fix_and_nothing_else_fails(mistake):
    step, what, fix = EXPECTED[mistake]
    result = commission(mistake, PARAMS, log=lambda s: None)
    fails = [c for c in result.checks if c.status is Status.FAIL]
    assert fails and {c.step for c in fails} == {step}, [(c.step, c.what) for c in fails]
    assert any(what in c.what and fix in c.fix for c in fails), [(c.what, c.fix) for c in fails]
    assert not [c for c in result.checks if c.status is Status.WARN]
    if mistake == "swapped_node_ids":
        assert result.learnt.node_ids == [2, 1]


def test_every_mistake_of_the_stand_is_tested():
    assert set(EXPECTED) == set(MISTAKES) - {"none"}


def test_the_overlays_carry_what_was_learnt_and_config_is_never_written(tmp_path):
    result = commission("zero_offset", PARAMS, log=lambda s: None)
    paths = {p.name: p for p in write_outputs(tmp_path / "out", result, "test")}
    assert set(paths) == {"driver_overlay.yaml", "robot_overlay.yaml", "report.md"}
    merged = load_parameters(f"{config_path('driver.yaml')},{paths['driver_overlay.yaml']}", "hop_driver")
    assert merged["drives.zero_offsets_rad"] == pytest.approx([0.3, 0.0], abs=1e-3)
    assert merged["drives.node_ids"] == [1, 2]
    robot = load_parameters(paths["robot_overlay.yaml"])
    assert robot["actuator.static_friction_nm"] == pytest.approx(emulator_defaults().motor["static_nm"], rel=0.15)
    assert yaml.safe_load(paths["driver_overlay.yaml"].read_text())   # a valid parameter file
    report = paths["report.md"].read_text()
    assert "| zero | FAIL |" in report and "1 FAIL, 0 WARN" in report
    with pytest.raises(ValueError, match="never into"):
        write_outputs(config_path("driver.yaml").parent / "commission", result, "test")


def test_the_step_fit_recovers_a_known_joint():
    """J q'' + B q' + S sign(q') + K (q - q0) = tau integrated finely, sampled every 2 ms with a
    step of torque and back: the fit gets the four back."""
    j_, b_, s_, k_ = 0.05, 0.35, 1.5, 20.0
    dt, q, qd = 1e-5, 0.0, 0.0
    t_s, qs, qds, taus = [], [], [], []
    for n in range(60000):
        tau = 9.0 if n < 30000 else 0.0
        if n % 200 == 0:
            t_s.append(n * dt), qs.append(q), qds.append(qd), taus.append(tau)
        qdd = (tau - b_ * qd - s_ * math.tanh(qd / 0.01) - k_ * q) / j_
        qd += dt * qdd
        q += dt * qd
    fit = fit_joint(np.array(t_s), np.array(qs), np.array(qds), np.array(taus))
    assert fit.r_squared > 0.99
    assert (fit.inertia_kgm2, fit.viscous_nms_per_rad, fit.static_nm, fit.stiffness_nm_per_rad) == pytest.approx(
        (j_, b_, s_, k_), rel=0.1)


def test_a_hand_move_tells_the_drive_its_direction_and_scale():
    config = _config()
    counts = 0.5 * config.counts_per_rad
    checks, seen = move_checks(1, 0.5, {1: 3, 2: int(counts)}, config, 0.05)   # joint2 counts up: polarity +1
    assert seen == (2, 1, pytest.approx(config.encoder_counts_per_rev, rel=1e-3))
    assert [c.status for c in checks] == [Status.FAIL] and "drives.polarity[1]: 1" in checks[0].fix
    checks, seen = move_checks(0, 0.5, {1: 2, 2: -1}, config, 0.05)
    assert seen is None and checks[0].status is Status.FAIL and "no drive" in checks[0].what


def test_the_operator_sees_a_live_readout_while_turning_a_joint(monkeypatch, capsys):
    """Interactive mode: the instruction, and the encoders shown (every READOUT_PERIOD_S) until
    the operator presses Enter, which comes here once a readout has been shown."""
    from hop_driver.commission import OperatorHands

    from graph import until

    calls = []
    prompts = []

    def enter_later(prompt):
        prompts.append(prompt)
        until(lambda: len(calls) >= 2, 30.0)
        return ""

    monkeypatch.setattr("builtins.input", enter_later)
    OperatorHands().move(0, "joint1", 0.5, lambda: calls.append(1) or "drive 1: 42 counts")
    assert "drive 1: 42 counts" in capsys.readouterr().out and calls
    assert "Turn joint1 alone by +0.500 rad" in prompts[0]
