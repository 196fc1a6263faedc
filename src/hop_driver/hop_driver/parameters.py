"""The CAN driver's parameters (driver.yaml), one declaration each (hop_vmc.parameters.ParamSpec).
Pure data.
"""

from __future__ import annotations

from hop_vmc.parameters import ParamSpec

SPECS: dict[str, ParamSpec] = {
    "autostart": ParamSpec(
        False,
        "configure the driver at start and activate it once the controller's commands arrive (on "
        "/hop/current_cmd, or from the VMC composed with it; otherwise through its lifecycle "
        "services)",
    ),
    "autostart_subscribers": ParamSpec(
        0,
        "with autostart: configure only once /joint_states has this many readers "
        "(the launcher counts them; 0: at once)",
        0.0,
        64.0,
    ),
    "autostart_subscriber_timeout_s": ParamSpec(
        10.0, "with autostart: configure after this long even with fewer readers [s]", 0.0, 600.0
    ),
    "autostart_settle_s": ParamSpec(0.5, "with autostart: and this long after the last of them matched [s]", 0.0, 10.0),
    "can.interface": ParamSpec("socketcan", "python-can interface (socketcan, pcan, kvaser, hop_unix, virtual, ...)"),
    "can.channel": ParamSpec("can0", "CAN channel (can0 on the robot)"),
    "can.bitrate": ParamSpec(1000000.0, "CAN bit rate [bit/s]", 10000.0, 1000000.0),
    "drives.node_ids": ParamSpec([1, 2], "CANopen node IDs of the drives, in joint order"),
    "drives.polarity": ParamSpec([1, -1], "+1 or -1 per drive: its positive direction against the joint's"),
    "drives.encoder_counts_per_rev": ParamSpec(16384.0, "motor-side encoder resolution [counts/rev]", 1.0, 1e9),
    "drives.zero_offsets_rad": ParamSpec(
        [0.0, 0.0],
        "what the encoder reads (joint side) with each joint at its zero, subtracted from the readings [rad]",
    ),
    "drives.heartbeat_ms": ParamSpec(20.0, "heartbeat producer time written to the drives [ms]", 1.0, 10000.0),
    "drives.heartbeat_timeout_s": ParamSpec(0.1, "no heartbeat this long: fault [s]", 0.001, 10.0),
    "drives.tpdo_timeout_cycles": ParamSpec(
        10.0, "no TPDO1 or TPDO2 for this many SYNCs seen on the bus: fault", 1.0, 1000.0
    ),
    "drives.receive_lag_timeout_s": ParamSpec(
        0.1,
        "the cycle this late, or our own SYNCs not seen back on the bus for this long "
        "(the receive thread, which runs the cycle, stalled): fault [s]",
        0.004,
        10.0,
    ),
    "drives.fault_reset_timeout_s": ParamSpec(
        0.1,
        "a drive still in Fault this long after the fault-reset edge "
        "(controlword bit 7 rising): the fault is latched again "
        "[s]",
        0.001,
        10.0,
    ),
    "drives.master_node_id": ParamSpec(
        100.0, "the node ID of our heartbeat (COB-ID 0x700 + it), sent every heartbeat_ms", 1.0, 127.0
    ),
    "drives.rpdo_timeout_ms": ParamSpec(
        20.0,
        "0x1400:5 on the drives, the set point's deadline: no RPDO this long and they "
        "hold "
        "zero current until the next [ms]; 0: off",
        0.0,
        65535.0,
    ),
    "drives.consumer_heartbeat_ms": ParamSpec(
        100.0,
        "0x1016 on the drives: our heartbeat missing this long makes them stop by themselves [ms]; 0: off",
        0.0,
        65535.0,
    ),
    "drives.abort_connection_option": ParamSpec(
        1.0,
        "0x6007 on the drives: their reaction to our missing heartbeat (0 "
        "none, 1 fault, 2 disable voltage, 3 quick stop)",
        0.0,
        3.0,
    ),
    "drives.enable_timeout_s": ParamSpec(1.0, "the CiA 402 enable sequence must finish within this [s]", 0.01, 10.0),
    "drives.sdo_timeout_s": ParamSpec(0.3, "SDO response time-out [s]", 0.001, 10.0),
    "safety.max_current_a": ParamSpec(40.0, "current commands are clamped to this [A]", 0.0, 200.0),
    "safety.command_timeout_s": ParamSpec(0.02, "no valid command this long: zero current [s]", 0.001, 10.0),
    "safety.disable_timeout_s": ParamSpec(
        0.5, "no valid command this long: disable and latch a fault [s]", 0.001, 60.0
    ),
    "safety.soft_start_s": ParamSpec(1.0, "after activation the current limit ramps up over this [s]", 0.0, 60.0),
    "safety.min_position_rad": ParamSpec([-0.3, -2.6], "lower joint limits [rad]"),
    "safety.max_position_rad": ParamSpec([2.6, 0.3], "upper joint limits [rad]"),
    "safety.max_velocity_rad_s": ParamSpec(40.0, "joint speed limit [rad/s]", 0.1, 1000.0),
    "safety.limit_damping_a_per_rad_s": ParamSpec(
        1.0, "outside a limit the current is -this * q_dot [A s/rad]", 0.0, 100.0
    ),
    "commission.move_rad": ParamSpec(
        0.5,
        "hop-commission: how far the operator turns each joint by hand (a jig or the stops make it exact) [rad]",
        0.05,
        3.0,
    ),
    "commission.reference_pose_rad": ParamSpec(
        [0.7754, -0.7754], "hop-commission: the joint angles of the pose at which the zero offsets are taken [rad]"
    ),
    "commission.step_current_a": ParamSpec(
        [3.0, -3.0], "hop-commission: the current step per joint with the leg in the air, away from the limits [A]"
    ),
    "commission.step_s": ParamSpec(
        0.3, "hop-commission: how long the current step lasts, and the rest after it [s]", 0.05, 5.0
    ),
    "commission.current_limit_a": ParamSpec(
        5.0, "hop-commission: the current limit while the drives are enabled [A]", 0.1, 100.0
    ),
    "commission.scale_tolerance": ParamSpec(
        0.05, "hop-commission: relative error of the encoder scale or a rated value that is still right", 0.001, 0.5
    ),
    "commission.fit_min_r_squared": ParamSpec(
        0.9, "hop-commission: a step fit this good or better is written into the robot overlay", 0.0, 1.0
    ),
    "commission.supervision_margin_ms": ParamSpec(
        25.0,
        "hop-commission: how much after its consumer time a drive may still report our heartbeat lost [ms]",
        0.0,
        1000.0,
    ),
    "commission.offset_tolerance_rad": ParamSpec(
        0.02, "hop-commission: zero offset error that is still right [rad]", 0.0001, 0.5
    ),
}
