"""Every parameter of the hop nodes: name, description, range, and whether it may change live.

Pure data (no ROS): the nodes turn each row into a ParameterDescriptor, docs/parameters.md is
generated from this table (hop_vmc/param_docs.py), and the tests check that every key in config/*.yaml has a row here.
"""

from __future__ import annotations

from typing import NamedTuple


class ParamSpec(NamedTuple):
    description: str
    low: float | None = None      # floating-point range of a number; None for strings, lists, bools
    high: float | None = None
    live: bool = False            # may change while the node runs (validated by the node)


#: Where each link's centre of mass is measured from (hop_vmc.config.LinkParams).
_LINK_COM = {"thigh": "from the hip along the thigh",
             "shank": "from the knee towards the toe (negative: behind the knee)",
             "crank": "from the hip along the crank (which points away from the shank's direction)",
             "coupler": "from the crank's end along the coupler"}

SPECS: dict[str, ParamSpec] = {
    # the robot (robot.yaml for the controller, sim.yaml for the plant)
    "joints": ParamSpec("joint names, in the order of /hop/current_cmd and of joint1, joint2 of the model"),
    "control_period_s": ParamSpec("control period [s] (paper: 2 ms)", 0.0005, 0.02),
    "leg.l1_m": ParamSpec("thigh length L1 [m]", 0.05, 2.0),
    "leg.l2_m": ParamSpec("shank length L2 [m]", 0.05, 2.0),
    "leg.l3_m": ParamSpec("coupler length L3 [m], = L1 for a parallelogram", 0.05, 2.0),
    "leg.l4_m": ParamSpec("crank length L4 [m]", 0.01, 2.0),
    "leg.min_length_m": ParamSpec("shortest usable leg length [m]", 0.01, 4.0),
    "leg.max_length_m": ParamSpec("longest usable leg length [m], below L1 + L2", 0.01, 4.0),
    "leg.max_angle_rad": ParamSpec("largest |leg angle| from the vertical accepted in a target [rad]", 0.0, 1.5),
    "mass.trunk_kg": ParamSpec("trunk mass at the hip, without the links and the foot [kg]", 0.1, 100.0),
    "mass.foot_kg": ParamSpec("foot mass, a point mass at the toe [kg]", 0.0, 10.0),
    "gravity_m_s2": ParamSpec("gravity [m/s^2]", 0.1, 30.0),
    **{f"links.{link}_{what}": ParamSpec(f"{link} {text}", low, high)
       for link, where in _LINK_COM.items()
       for what, text, low, high in (("kg", "mass [kg]", 0.0, 100.0),
                                     ("com_m", f"centre of mass, {where} [m]", -2.0, 2.0),
                                     ("inertia_kgm2", "inertia about its centre of mass [kg m^2]", 0.0, 10.0))},
    "rail.friction_n": ParamSpec("Coulomb friction of the guide rail [N]", 0.0, 200.0),
    "rail.friction_velocity_eps_m_s": ParamSpec("velocity scale of the smoothed sign of the rail friction "
                                                "[m/s]", 1e-5, 1.0),
    "actuator.gear_ratio": ParamSpec("reduction ratio N", 1.0, 500.0),
    "actuator.torque_constant_nm_per_a": ParamSpec("motor torque constant C [N m/A], motor side", 1e-4, 10.0),
    "actuator.max_current_a": ParamSpec("current limit [A]", 0.0, 200.0),
    "actuator.rated_current_a": ParamSpec("continuous current [A]", 0.0, 200.0),
    "actuator.max_torque_nm": ParamSpec("output torque limit [N m]", 0.0, 2000.0),
    "actuator.rotor_inertia_kgm2": ParamSpec("rotor inertia [kg m^2], motor side", 0.0, 1.0),
    "actuator.viscous_friction_nms_per_rad": ParamSpec("viscous friction B [N m s/rad], output side", 0.0, 100.0),
    "actuator.static_friction_nm": ParamSpec("static friction S [N m], output side", 0.0, 100.0),
    "actuator.friction_velocity_eps_rad_s": ParamSpec("velocity scale of the smoothed sign of S [rad/s]", 1e-5, 10.0),
    "actuator.static_friction_compensation": ParamSpec("fraction of S added to the commanded current", 0.0, 1.0),
    "actuator.viscous_friction_compensation": ParamSpec("fraction of B q_dot added to the commanded current", 0.0, 1.0),
    "vmc.angle_stiffness_nm_per_rad": ParamSpec("torsional stiffness keeping the leg vertical [N "
                                                "m/rad]", 0.0, 500.0, True),
    "vmc.angle_damping_nms_per_rad": ParamSpec("torsional damping [N m s/rad]", 0.0, 50.0, True),
    "vmc.latency_compensation": ParamSpec(
        "answer a joint state that came more than a period late for the leg as it will be when the set point acts "
        "(q + q_dot * lead); false: as sampled", live=True),
    "vmc.max_command_lead_s": ParamSpec("the most that compensation looks ahead [s]", 0.0, 0.1, True),
    "vmc_limits.max_k_length_n_per_m": ParamSpec("largest radial stiffness a VMC target may ask for [N/m]", 0.0, 1e5),
    "vmc_limits.max_c_length_ns_per_m": ParamSpec("largest radial damping a VMC target may ask for [N s/m]", 0.0, 1e4),
    "vmc_limits.max_k_angle_nm_per_rad": ParamSpec("largest torsional stiffness in a VMC target [N m/rad]", 0.0, 1e4),
    "vmc_limits.max_c_angle_nms_per_rad": ParamSpec("largest torsional damping in a VMC target [N m s/rad]", 0.0, 1e3),
    "flight_vmc.leg_length_m": ParamSpec("flight VMC rest length [m] (paper: 0.5)", 0.05, 4.0),
    "flight_vmc.k_length_n_per_m": ParamSpec("flight VMC stiffness [N/m] (paper: 1000)", 0.0, 1e5, True),
    "flight_vmc.c_length_ns_per_m": ParamSpec("flight VMC damping [N s/m] (paper: 30)", 0.0, 1e4, True),
    "takeoff_vmc.leg_length_m": ParamSpec("takeoff VMC rest length [m] (paper: 0.6)", 0.05, 4.0),
    "takeoff_vmc.c_length_ns_per_m": ParamSpec("takeoff VMC damping [N s/m] (paper: 0)", 0.0, 1e4),
    "takeoff_vmc.min_k_n_per_m": ParamSpec("lowest takeoff stiffness the planner commands [N/m]", 1.0, 1e5),
    "takeoff_vmc.max_k_n_per_m": ParamSpec("highest takeoff stiffness the planner commands [N/m]", 1.0, 1e5),
    "contact.estimate": ParamSpec("estimate the toe's ground force from joints and currents for touchdown and liftoff"),
    "markers.rate_hz": ParamSpec("rate of /hop/leg_markers while someone subscribes [Hz]", 1.0, 500.0),
    "markers.ground_step_m": ParamSpec("in the leg's picture, a ground found this much away from the last at touchdown "
                                       "is a new ground (a stool); less is the estimate's error [m]", 0.001, 1.0),
    "markers.max_liftoff_accel_m_s2": ParamSpec("in the leg's picture, a stance sample whose speed jumped faster than "
                                                "this is taken for the leg already in the air [m/s^2]", 1.0, 1e4),
    "markers.bias_weight": ParamSpec("how much of each touchdown's error the picture's flight estimate learns "
                                     "(0-1)", 0.0, 1.0),
    "contact.filter_hz": ParamSpec("low-pass of the ground force estimate [Hz]", 1.0, 1000.0),
    "contact.identify_link_scale": ParamSpec("learn the force estimate's link scale (how heavy the links really are "
                                             "against robot.yaml's) from the flights, where the estimate must read "
                                             "zero"),
    "contact.link_scale_prior_weight_n2": ParamSpec("weight of the link scale's prior (1: robot.yaml's links), as a "
                                                    "sum of squared links' force [N^2]", 1e-6, 1e12),
    "contact.link_scale_forgetting": ParamSpec("forgetting factor of the link scale per flight", 1e-3, 1.0),
    "contact.link_scale_max": ParamSpec("the link scale is kept in [0, this]", 1e-3, 100.0),
    "contact.link_scale_min_links_force_n": ParamSpec("flight samples whose links' part of the estimate is smaller "
                                                      "than this do not teach the link scale (the velocity noise in "
                                                      "both parts would bias it low) [N]", 0.0, 10000.0),
    "contact.link_scale_guard_s": ParamSpec("flight samples this close before the touchdown decision do not teach the "
                                            "link scale (the impact comes first) [s]", 1e-4, 1.0),
    "state_machine.touchdown_force_n": ParamSpec("touchdown when the estimated vertical ground force exceeds this "
                                                 "[N]", 0.0, 10000.0),
    "state_machine.liftoff_force_n": ParamSpec("liftoff (in takeoff) when the estimated ground force falls below this "
                                               "[N]", 0.0, 10000.0),
    "state_machine.touchdown_compression_m": ParamSpec("touchdown when the leg is this much shorter than the flight "
                                                       "length [m]", 0.0, 0.2),
    "state_machine.bottom_speed_m_s": ParamSpec("bottom when |trunk rate| is below this ... [m/s] (paper: "
                                                "0.01)", 0.0, 1.0),
    "state_machine.bottom_dwell_s": ParamSpec("... for this long [s]", 0.0, 1.0),
    "state_machine.liftoff_length_m": ParamSpec("liftoff when the leg has extended to this length [m]", 0.05, 4.0),
    "state_machine.min_flight_s": ParamSpec("no touchdown is detected sooner than this after liftoff [s]", 0.0, 1.0),
    "state_machine.touchdown_timeout_s": ParamSpec("stance without a bottom this long: take off anyway [s]", 0.0, 10.0),
    "state_machine.takeoff_timeout_s": ParamSpec("thrust without liftoff this long: back to the flight VMC "
                                                 "[s]", 0.0, 10.0),
    "summit.g_prime_m_s2": ParamSpec("g' of eq. 13 for the 'eq13' estimator [m/s^2] (paper: 11)", 0.1, 30.0),
    "planner.initial_target_m": ParamSpec("summit height to hop to before any target arrives [m]", 0.0, 5.0),
    "planner.min_target_m": ParamSpec("lowest accepted target [m] (further narrowed to what the map "
                                      "reaches)", 0.0, 5.0),
    "planner.max_target_m": ParamSpec("highest accepted target [m] (further narrowed to what the map "
                                      "reaches)", 0.0, 5.0),
    "planner.adaptation": ParamSpec("what each hop teaches the planner: 'relative' (the map asked for h_d (1 + r)) or "
                                    "'rls' (recursive least squares on h = a f(k, h_B) + b)"),
    "planner.rls_forgetting": ParamSpec("'rls': forgetting factor per hop (1: no forgetting)", 0.5, 1.0),
    "planner.rls_scale_std": ParamSpec("'rls': prior standard deviation of the map's scale a", 1e-4, 1.0),
    "planner.rls_noise_m": ParamSpec("'rls': how much a hop's measured height scatters around the corrected map "
                                     "[m]", 1e-4, 1.0),
    "planner.rls_h_b_slope_std": ParamSpec("'rls': prior standard deviation of the slope c of the correction in the "
                                           "bottom height [m/m]; 0: h = a f + b", 0.0, 10.0),
    "planner.rls_h_b_ref_m": ParamSpec("'rls': the bottom height h_ref the slope is counted from [m]", 0.0, 1.0),
    "planner.rls_offset_std_m": ParamSpec("'rls': prior standard deviation of the map's offset b [m]", 1e-4, 1.0),
    "planner.estimator": ParamSpec("summit estimator: 'asymmetric' (rail friction up and down) or 'eq13'"),
    "planner.correction_gain": ParamSpec("gain of the per-hop relative correction of the map (0: open "
                                         "loop)", 0.0, 1.0, True),
    "planner.max_correction_ratio": ParamSpec("largest |relative correction| of the map", 0.0, 2.0, True),
    "planner.outlier_m": ParamSpec("a hop this far from its target is not learned from [m]", 0.0, 5.0, True),
    "planner.flight_check_ratio": ParamSpec("a hop whose summit from the flight time and from the liftoff speed (v^2 / "
                                            "2 g_up) differ by more than this fraction landed elsewhere than it took "
                                            "off (the ground moved): not learned from; 0: no check", 0.0, 10.0, True),
    "planner.liftoff_rate_drop_m_s": ParamSpec("the foot has left the ground when the hip's rate relative to the toe "
                                               "falls this far below the ballistic continuation of the last stance "
                                               "sample (the flight VMC pulls it up) [m/s]", 1e-3, 100.0, True),
    "planner.down_summit_m": ParamSpec("a hop whose summit estimate is below this is no hop (the leg is down) "
                                       "[m]", 0.0, 1.0),
    "planner.down_hops": ParamSpec("this many such hops in a row: the planner stops (phase stopped, the run "
                                   "ends)", 1.0, 100.0),
    "planner.disturbed_gap_s": ParamSpec("a hop with a joint-state interval longer than this in its stance or at its "
                                         "touchdown or liftoff (the drives held a set point that long: a stalled loop, "
                                         "a late SYNC) is disturbed, and so is the hop that lands from it: flagged in "
                                         "/hop/hop_report, not learned from [s]", 1e-4, 10.0, True),
    "planner.liftoff_search_s": ParamSpec("how long after the liftoff decision that drop is looked for; without one "
                                          "the liftoff is where the force ran out [s]", 0.0, 1.0, True),
    "planner.liftoff_fit_samples": ParamSpec("unfiltered force values in the line whose zero says when the force ran "
                                             "out", 2, 100, True),
    "planner.height_map_form": ParamSpec("which form of the height map file solves for k: 'grid' (the simulated "
                                         "heights, bilinear) or 'quadratic' (the paper's eq. 17)"),
    "planner.height_map_file": ParamSpec("height map file; empty: height_map.yaml in config/"),
    "planner.publish_tick": ParamSpec("publish /hop/planner/tick after each sample (for a lockstep simulator)"),
    # the simulator (sim.yaml)
    "ground.height_m": ParamSpec("initial ground height [m] (changed live on /hop/sim/ground_height)", -10.0, 10.0),
    "ground.stiffness_n_per_m": ParamSpec("ground stiffness [N/m]", 1.0, 1e8),
    "ground.damping_ns_per_m": ParamSpec("ground damping [N s/m]", 0.0, 1e6),
    "ground.tangential_stiffness_n_per_m": ParamSpec("tangential stiffness of the foot's contact [N/m]", 0.0, 1e8),
    "ground.tangential_damping_ns_per_m": ParamSpec("tangential damping of the foot's contact [N s/m]", 0.0, 1e6),
    "ground.friction_coefficient": ParamSpec("Coulomb friction coefficient of the foot on the ground", 0.0, 10.0),
    "sim.dt_s": ParamSpec("internal integration step [s]", 1e-6, 1e-3),
    "sim.initial_hip_height_m": ParamSpec("hip height above the ground at start [m] (dropped from there)", 0.1, 5.0),
    "sim.initial_leg_length_m": ParamSpec("leg length at start [m]", 0.05, 4.0),
    "sim.encoder_counts_per_rev": ParamSpec("encoder resolution at the joint [counts/rev]; 0 = none", 0.0, 1e9),
    "sim.encoder_noise_rad": ParamSpec("standard deviation of the joint angle noise [rad]", 0.0, 1.0),
    "sim.velocity_noise_rad_s": ParamSpec("standard deviation of the joint velocity noise [rad/s]", 0.0, 10.0),
    "sim.clock_mode": ParamSpec("'realtime' (wall clock, 500 Hz) or 'lockstep' (publishes /clock, waits for each "
                                "command)"),
    "sim.lockstep_timeout_s": ParamSpec("lockstep: wall time to wait for a command, tick or ack before stepping "
                                        "without it [s]", 0.001, 10.0),
    "sim.lockstep_wait_for_planner": ParamSpec("lockstep: also wait for the planner's tick of each step"),
    "sim.start_after_nodes": ParamSpec("hold the start until each node of this comma-separated list (the recorder, the "
                                       "scenario) subscribes to /hop/sim/truth; empty: no wait"),
    "sim.lockstep_wait_for_recorder": ParamSpec("lockstep: also wait for the recorder's ack of each step on "
                                                "/hop/record/ack, past sim.lockstep_timeout_s as long as the recorder "
                                                "is in the graph"),
    "sim.command_delay_periods": ParamSpec("control periods of delay added to each current command beyond the one of "
                                           "the loop (a slow bus or drive)", 0.0, 50.0),
    "sim.effort_viscous_friction_nms_per_rad": ParamSpec("viscous friction the driver's actuator model subtracts when "
                                                         "it reports the effort [N m s/rad] "
                                                         "(robot.yaml's)", 0.0, 100.0),
    "sim.effort_static_friction_nm": ParamSpec("static friction the driver's actuator model subtracts when it reports "
                                               "the effort [N m] (robot.yaml's)", 0.0, 100.0),
    "sim.seed": ParamSpec("seed of the sensor noise", 0.0, 2.0 ** 31),
    "sim.fall_height_m": ParamSpec("hip below this height above the ground counts as a fall [m]", 0.0, 2.0),
    # benchmarks (sim.yaml, driver.yaml)
    "bench.timing_file": ParamSpec("write the loop's timing (publish and command times per cycle, .npz) here at exit; "
                                   "empty: off"),
    # the recorder (record.yaml)
    "record.output": ParamSpec("the bag folder to create; empty: hop_<YYYYmmdd_HHMMSS> in the working folder"),
    "record.storage": ParamSpec("'mcap' or 'sqlite3'"),
    "record.topics": ParamSpec("topic names, or prefixes ending in '/' (matched as topics appear)"),
    "record.flush_period_s": ParamSpec("the bag is flushed to the disk this often [s]", 0.01, 60.0),
    "record.discovery_period_s": ParamSpec("the graph is searched for new matching topics this often [s]", 0.05, 60.0),
    "record.queue_depth": ParamSpec("subscription depth per topic", 1.0, 100000.0),
    "record.lockstep": ParamSpec("join a lockstep simulator: ack each step on /hop/record/ack once its messages are "
                                 "taken"),
    "record.lockstep_topics": ParamSpec("lockstep: the per-step topics whose every message must be taken before the "
                                        "ack"),
    # the driver (driver.yaml)
    "autostart": ParamSpec("configure the driver at start and activate it once the controller's commands arrive (on "
                           "/hop/current_cmd, or from the VMC composed with it; otherwise through its lifecycle "
                           "services)"),
    "autostart_subscribers": ParamSpec(
        "with autostart: configure only once /joint_states has this many readers "
        "(the launcher counts them; 0: at once)",
        0.0, 64.0),
    "autostart_subscriber_timeout_s": ParamSpec("with autostart: configure after this long even with fewer readers [s]",
                                                0.0, 600.0),
    "autostart_settle_s": ParamSpec("with autostart: and this long after the last of them matched [s]", 0.0, 10.0),
    "can.interface": ParamSpec("python-can interface (socketcan, pcan, kvaser, hop_unix, virtual, ...)"),
    "can.channel": ParamSpec("CAN channel (can0 on the robot)"),
    "can.bitrate": ParamSpec("CAN bit rate [bit/s]", 10000.0, 1000000.0),
    "drives.node_ids": ParamSpec("CANopen node IDs of the drives, in joint order"),
    "drives.polarity": ParamSpec("+1 or -1 per drive: its positive direction against the joint's"),
    "drives.encoder_counts_per_rev": ParamSpec("motor-side encoder resolution [counts/rev]", 1.0, 1e9),
    "drives.zero_offsets_rad": ParamSpec("what the encoder reads (joint side) with each joint at its zero, subtracted "
                                         "from the readings [rad]"),
    "drives.heartbeat_ms": ParamSpec("heartbeat producer time written to the drives [ms]", 1.0, 10000.0),
    "drives.heartbeat_timeout_s": ParamSpec("no heartbeat this long: fault [s]", 0.001, 10.0),
    "drives.tpdo_timeout_cycles": ParamSpec("no TPDO1 or TPDO2 for this many SYNCs seen on the bus: "
                                            "fault", 1.0, 1000.0),
    "drives.receive_lag_timeout_s": ParamSpec(
        "our own SYNCs not seen back on the bus for this long (receive thread stalled): fault [s]", 0.004, 10.0),
    "drives.fault_reset_timeout_s": ParamSpec("a drive still in Fault this long after the fault-reset edge "
                                              "(controlword bit 7 rising): the fault is latched again "
                                              "[s]", 0.001, 10.0),
    "drives.master_node_id": ParamSpec("the node ID of our heartbeat (COB-ID 0x700 + it), sent every "
                                       "heartbeat_ms", 1.0, 127.0),
    "drives.rpdo_timeout_ms": ParamSpec("0x1400:5 on the drives, the set point's deadline: no RPDO this long and they "
                                        "hold "
                                        "zero current until the next [ms]; 0: off", 0.0, 65535.0),
    "drives.consumer_heartbeat_ms": ParamSpec("0x1016 on the drives: our heartbeat missing this long makes them stop "
                                              "by themselves [ms]; 0: off", 0.0, 65535.0),
    "drives.abort_connection_option": ParamSpec("0x6007 on the drives: their reaction to our missing heartbeat (0 "
                                                "none, 1 fault, 2 disable voltage, 3 quick stop)", 0.0, 3.0),
    "drives.enable_timeout_s": ParamSpec("the CiA 402 enable sequence must finish within this [s]", 0.01, 10.0),
    "drives.sdo_timeout_s": ParamSpec("SDO response time-out [s]", 0.001, 10.0),
    "safety.max_current_a": ParamSpec("current commands are clamped to this [A]", 0.0, 200.0),
    "safety.command_timeout_s": ParamSpec("no valid command this long: zero current [s]", 0.001, 10.0),
    "safety.disable_timeout_s": ParamSpec("no valid command this long: disable and latch a fault [s]", 0.001, 60.0),
    "safety.soft_start_s": ParamSpec("after activation the current limit ramps up over this [s]", 0.0, 60.0),
    "safety.min_position_rad": ParamSpec("lower joint limits [rad]"),
    "safety.max_position_rad": ParamSpec("upper joint limits [rad]"),
    "safety.max_velocity_rad_s": ParamSpec("joint speed limit [rad/s]", 0.1, 1000.0),
    "safety.limit_damping_a_per_rad_s": ParamSpec("outside a limit the current is -this * q_dot [A s/rad]", 0.0, 100.0),
    # the emulated drives (emulated_drives.yaml)
    "emulator.inertia_kgm2": ParamSpec("emulated joint inertia [kg m^2]", 1e-6, 100.0),
    "emulator.viscous_nms_per_rad": ParamSpec("emulated joint viscous friction [N m s/rad]", 0.0, 100.0),
    "emulator.static_nm": ParamSpec("emulated joint static friction [N m]", 0.0, 100.0),
    "emulator.load_stiffness_nm_per_rad": ParamSpec("emulated load spring back to the start pose [N m/rad]", 0.0, 1e4),
    "emulator.rated_torque_nm": ParamSpec("emulated drive's motor rated torque 0x6076 [N m], motor side; 0: torque "
                                          "constant x rated current", 0.0, 100.0),
    "emulator.max_torque_permille": ParamSpec("emulated drive's max torque 0x6072 [per mille of 0x6076]; 0: what "
                                              "actuator.max_current_a gives", 0.0, 10000.0),
    "emulator.enable_delay_s": ParamSpec("emulated drive: switched on -> operation enabled takes this long "
                                         "[s]", 0.0, 1.0),
    "emulator.fault_reaction_s": ParamSpec("emulated drive: 'fault reaction active' this long before Fault "
                                           "[s]", 0.0, 1.0),
    "emulator_initial_rad": ParamSpec("start angles of the emulated joints [rad]"),
}
