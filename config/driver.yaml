# The CAN driver (hop_driver) for the two Elmo drives, as on the robot: socketcan can0 (docs/driver.md,
# "Running on the robot"). The emulated drives (hop_sim) read it for the robot's IDs, encoders,
# polarity and zero offsets; what is behind them: emulated_drives.yaml. The joints, the control
# period (the SYNC period, 0x1006) and the actuator are the robot's: robot.yaml, which the driver
# reads first (this file's values win).
/**:
  ros__parameters:
    autostart: false                   # configure at start, activate once the controller's commands arrive (the launcher sets it; on the robot, activate by hand)
    autostart_subscribers: 0           # with autostart: configure once /joint_states has this many readers (launch/robot.py counts them)
    autostart_subscriber_timeout_s: 10.0   # ... or after this long, with a warning
    autostart_settle_s: 0.5            # ... and this long after the last matched (a reader matching the 500 Hz stream held the loop ~335 ms)
    can:
      interface: "socketcan"           # python-can interface: socketcan, pcan, kvaser, hop_unix (launch/robot.py --emulate), ...
      channel: "can0"
      bitrate: 1000000.0
    drives:
      node_ids: [1, 2]                 # CANopen node IDs of joint1, joint2
      polarity: [1, -1]                # +1: the drive's positive direction is the joint's
      encoder_counts_per_rev: 16384.0  # motor-side encoder [counts/rev]
      zero_offsets_rad: [0.0, 0.0]     # what the encoder reads (joint side) with the joint at its zero; subtracted from each reading [rad]
      heartbeat_ms: 20.0               # heartbeat producer time written to 0x1017
      heartbeat_timeout_s: 0.1         # no heartbeat this long: fault
      master_node_id: 100.0            # our own heartbeat (COB-ID 0x764), every heartbeat_ms, which the drives consume
      consumer_heartbeat_ms: 100.0     # 0x1016 on the drives: our heartbeat missing 100 ms (this process hung or died): they stop by themselves
      rpdo_timeout_ms: 20.0            # 0x1400:5 on the drives: no set point this long (our cycle late or dead): they hold zero current until the next
      abort_connection_option: 1.0     # 0x6007: their reaction, 1 = fault (motor off); 2 disable voltage, 3 quick stop
      tpdo_timeout_cycles: 10.0        # no TPDO1 or TPDO2 for this many SYNCs on the bus (20 ms): fault
      receive_lag_timeout_s: 0.1       # the cycle this late, or our SYNCs not seen back on the bus this long (receive thread stalled): fault
      enable_timeout_s: 1.0            # CiA 402 enable sequence must finish within this
      fault_reset_timeout_s: 0.1       # ~/reset_fault: a drive still in Fault this long after the reset edge: the fault is latched again
      sdo_timeout_s: 0.3
    safety:
      max_current_a: 40.0              # commands are clamped to this
      command_timeout_s: 0.02          # no valid command this long: zero current
      disable_timeout_s: 0.5           # ... this long: drives disabled, fault latched
      soft_start_s: 1.0                # after activation the current limit ramps up over this
      min_position_rad: [-0.3, -2.6]   # joint limits (leg length ~0.2-0.68 m with the leg near vertical)
      max_position_rad: [2.6, 0.3]
      max_velocity_rad_s: 40.0
      limit_damping_a_per_rad_s: 1.0   # outside a limit: i = -d q_dot
