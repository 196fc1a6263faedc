"""CANopen / CiA 402 frames byte by byte, the power state machine, the safety rules."""

import math

import numpy as np
import pytest

from hop_driver.protocol import (
    DRIVE_TRANSITIONS,
    ENABLE_PATH,
    STATUSWORD_OF,
    Cob,
    Control,
    Emcy,
    Obj,
    Rpdo1,
    State,
    Tpdo1,
    Tpdo2,
    command_of,
    decode_emcy,
    decode_rpdo1,
    decode_tpdo1,
    decode_tpdo2,
    drive_next_state,
    encode_emcy,
    encode_rpdo1,
    encode_tpdo1,
    encode_tpdo2,
    pdo_mapping_entry,
    state_from_statusword,
)
from hop_driver.safety import (
    DAMP,
    CommandError,
    SafetyParams,
    SafetyState,
    accept_command,
    current_limit_a,
    latch,
    safe_output,
    validate_command,
)


def test_cob_ids_of_node_2():
    assert (Cob.TPDO1 + 2, Cob.RPDO1 + 2, Cob.TPDO2 + 2) == (0x182, 0x202, 0x282)
    assert (Cob.SDO_RX + 2, Cob.SDO_TX + 2, Cob.EMCY + 2, Cob.HEARTBEAT + 2) == (0x602, 0x582, 0x082, 0x702)


def test_rpdo1_bytes():
    # controlword 0x000F (enable operation), torque +1000 per mille = 0x03E8, little endian
    assert encode_rpdo1(Rpdo1(0x000F, 1000)) == bytes([0x0F, 0x00, 0xE8, 0x03])
    # -1 per mille is 0xFFFF; a set point beyond int16 is saturated, not wrapped
    assert encode_rpdo1(Rpdo1(0x0006, -1)) == bytes([0x06, 0x00, 0xFF, 0xFF])
    assert encode_rpdo1(Rpdo1(0x000F, 99999)) == bytes([0x0F, 0x00, 0xFF, 0x7F])
    assert decode_rpdo1(bytes([0x0F, 0x00, 0x18, 0xFC])) == Rpdo1(0x000F, -1000)


def test_tpdo_bytes():
    # position 0x00012345 counts, velocity -2 counts/s
    data = bytes([0x45, 0x23, 0x01, 0x00, 0xFE, 0xFF, 0xFF, 0xFF])
    assert encode_tpdo1(Tpdo1(0x12345, -2)) == data and decode_tpdo1(data) == Tpdo1(0x12345, -2)
    # statusword 0x0637 (operation enabled, voltage enabled, remote, target reached), current 500 per mille
    data2 = bytes([0x37, 0x06, 0xF4, 0x01])
    assert encode_tpdo2(Tpdo2(0x0637, 500)) == data2 and decode_tpdo2(data2) == Tpdo2(0x0637, 500)


def test_emcy_bytes():
    # error code 0x2310 (current, device output side), error register 0x01, no vendor data
    data = bytes([0x10, 0x23, 0x01, 0, 0, 0, 0, 0])
    assert encode_emcy(Emcy(0x2310, 0x01, b"")) == data
    assert decode_emcy(data) == Emcy(0x2310, 0x01, b"\0" * 5)


def test_pdo_mapping_entries():
    assert pdo_mapping_entry(Obj.CONTROLWORD, 0, 16) == 0x60400010
    assert pdo_mapping_entry(Obj.TARGET_TORQUE, 0, 16) == 0x60710010
    assert pdo_mapping_entry(Obj.POSITION_ACTUAL, 0, 32) == 0x60640020


@pytest.mark.parametrize("state", list(State))
def test_statusword_round_trip(state):
    assert state_from_statusword(STATUSWORD_OF[state]) is state
    assert state_from_statusword(STATUSWORD_OF[state] | 0x0200 | 0x0400) is state  # remote, target reached


@pytest.mark.parametrize("controlword,command", [
    (0x0000, Control.DISABLE_VOLTAGE), (0x0002, Control.QUICK_STOP), (0x0006, Control.SHUTDOWN),
    (0x0007, Control.SWITCH_ON), (0x000F, Control.ENABLE_OPERATION), (0x0080, Control.FAULT_RESET),
    (0x008F, Control.FAULT_RESET), (0x000D, Control.DISABLE_VOLTAGE)])
def test_controlword_commands(controlword, command):
    assert command_of(controlword) is command


@pytest.mark.parametrize("start,command", sorted(DRIVE_TRANSITIONS, key=lambda k: (k[0].value, k[1])))
def test_every_drive_transition(start, command):
    assert drive_next_state(start, int(command)) is DRIVE_TRANSITIONS[(start, command)]


def test_fault_is_left_only_by_fault_reset():
    for command in Control:
        expected = State.SWITCH_ON_DISABLED if command is Control.FAULT_RESET else State.FAULT
        assert drive_next_state(State.FAULT, int(command)) is expected


def test_the_enable_path_reaches_operation_enabled_from_every_state_but_fault():
    for start in State:
        state = start
        for _ in range(6):
            state = drive_next_state(state, ENABLE_PATH[state])
        if start is State.FAULT:
            assert state is State.FAULT  # needs an explicit fault reset
        elif start not in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
            assert state is State.OPERATION_ENABLED, start


P = SafetyParams(max_current_a=30.0, command_timeout_s=0.02, disable_timeout_s=0.5, soft_start_s=1.0,
                 min_position_rad=(-1.0, -1.0), max_position_rad=(1.0, 1.0), max_velocity_rad_s=10.0)
Q0, QD0 = np.zeros(2), np.zeros(2)


def active(t=0.0):
    return SafetyState(activated_t_s=t - 10.0)  # soft start long over


def test_commands_are_clamped_and_bad_ones_rejected_and_counted():
    s = accept_command(active(), [50.0, -10.0], 2, 0.0)
    assert list(safe_output(P, s, 0.001, Q0, QD0).current_a) == [30.0, -10.0]
    for bad in ([1.0], [1.0, 2.0, 3.0], [math.nan, 0.0], [math.inf, 0.0]):
        s2 = accept_command(s, bad, 2, 0.005)
        assert s2.rejected == s.rejected + 1 and s2.command_t_s == 0.0  # the old one stays, and ages
    with pytest.raises(CommandError):
        validate_command([math.nan, 1.0], 2)


def test_watchdog_zero_then_disable_exactly_at_the_deadlines():
    s = accept_command(active(), [5.0, 5.0], 2, 0.0)
    assert safe_output(P, s, 0.020, Q0, QD0).current_a.tolist() == [5.0, 5.0]   # at the deadline: still on
    v = safe_output(P, s, 0.0201, Q0, QD0)                                      # just after: zero, enabled
    assert v.current_a.tolist() == [0.0, 0.0] and v.enable and v.new_fault is None
    v = safe_output(P, s, 0.5001, Q0, QD0)
    assert not v.enable and "no valid command" in v.new_fault


def test_joint_limits_give_damping_only_and_a_fault():
    s = accept_command(active(), [20.0, 20.0], 2, 0.0)
    v = safe_output(P, s, 0.001, np.array([1.2, 0.0]), np.array([3.0, -1.0]))
    assert v.new_fault.startswith("joint 1 position") and v.enable
    assert v.current_a.tolist() == [-3.0, 1.0]   # opposing the velocity, 1 A per rad/s
    latched = latch(s, v.new_fault, DAMP)
    assert safe_output(P, latched, 0.002, Q0, np.array([2.0, 0.0])).current_a.tolist() == [-2.0, 0.0]
    v = safe_output(P, s, 0.001, Q0, np.array([0.0, 11.0]))
    assert v.new_fault.startswith("joint 2 velocity")


def test_soft_start_ramps_the_limit():
    s = accept_command(SafetyState(activated_t_s=0.0), [30.0, -30.0], 2, 0.25)
    assert current_limit_a(P, s, 0.25) == pytest.approx(7.5)
    assert safe_output(P, s, 0.25, Q0, QD0).current_a.tolist() == pytest.approx([7.5, -7.5])
    assert current_limit_a(P, s, 2.0) == 30.0
    assert current_limit_a(P, SafetyState(), 5.0) == 0.0   # not activated: nothing


def test_a_latched_fault_keeps_its_first_cause_and_disables():
    s = latch(active(), "EMCY 0x2310", "disable")
    s = latch(s, "later fault", "disable")
    assert s.fault == "EMCY 0x2310"
    v = safe_output(P, accept_command(s, [5.0, 5.0], 2, 0.0), 0.001, Q0, QD0)
    assert v.current_a.tolist() == [0.0, 0.0] and not v.enable
