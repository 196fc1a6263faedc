"""The planner's parameters (robot.yaml: the state machine, the contact estimate, the height control,
the leg's markers) and the recorder's (record.yaml), one declaration each (hop_vmc.parameters.ParamSpec).
Pure data.
"""

from __future__ import annotations

from hop_vmc.parameters import ParamSpec

SPECS: dict[str, ParamSpec] = {
    "takeoff_vmc.leg_length_m": ParamSpec(0.6, "takeoff VMC rest length [m] (paper: 0.6)", 0.05, 4.0),
    "takeoff_vmc.c_length_ns_per_m": ParamSpec(0.0, "takeoff VMC damping [N s/m] (paper: 0)", 0.0, 1e4),
    "takeoff_vmc.min_k_n_per_m": ParamSpec(800.0, "lowest takeoff stiffness the planner commands [N/m]", 1.0, 1e5),
    "takeoff_vmc.max_k_n_per_m": ParamSpec(3000.0, "highest takeoff stiffness the planner commands [N/m]", 1.0, 1e5),
    "contact.estimate": ParamSpec(
        True, "estimate the toe's ground force from joints and currents for touchdown and liftoff"
    ),
    "markers.rate_hz": ParamSpec(20.0, "rate of /hop/leg_markers while someone subscribes [Hz]", 1.0, 500.0),
    "markers.ground_step_m": ParamSpec(
        0.05,
        "in the leg's picture, a ground found this much away from the last at touchdown "
        "is a new ground (a stool); less is the estimate's error [m]",
        0.001,
        1.0,
    ),
    "markers.max_liftoff_accel_m_s2": ParamSpec(
        200.0,
        "in the leg's picture, a stance sample whose speed jumped faster than "
        "this is taken for the leg already in the air [m/s^2]",
        1.0,
        1e4,
    ),
    "markers.bias_weight": ParamSpec(
        0.5, "how much of each touchdown's error the picture's flight estimate learns (0-1)", 0.0, 1.0
    ),
    "contact.filter_hz": ParamSpec(60.0, "low-pass of the ground force estimate [Hz]", 1.0, 1000.0),
    "contact.identify_link_scale": ParamSpec(
        True,
        "learn the force estimate's link scale (how heavy the links really are "
        "against robot.yaml's) from the flights, where the estimate must read "
        "zero",
    ),
    "contact.link_scale_prior_weight_n2": ParamSpec(
        10000.0,
        "weight of the link scale's prior (1: robot.yaml's links), as a sum of squared links' force (one flight "
        "gives 3e4-2e5) [N^2]",
        1e-6,
        1e12,
    ),
    "contact.link_scale_forgetting": ParamSpec(0.9, "forgetting factor of the link scale per flight", 1e-3, 1.0),
    "contact.link_scale_max": ParamSpec(3.0, "the link scale is kept in [0, this]", 1e-3, 100.0),
    "contact.link_scale_min_links_force_n": ParamSpec(
        10.0,
        "flight samples whose links' part of the estimate is smaller "
        "than this do not teach the link scale (the velocity noise in "
        "both parts would bias it low) [N]",
        0.0,
        10000.0,
    ),
    "contact.link_scale_guard_s": ParamSpec(
        0.02,
        "flight samples this close before the touchdown decision do not teach the "
        "link scale (the impact comes first) [s]",
        1e-4,
        1.0,
    ),
    "state_machine.touchdown_force_n": ParamSpec(
        40.0, "touchdown when the estimated vertical ground force exceeds this [N]", 0.0, 10000.0
    ),
    "state_machine.liftoff_force_n": ParamSpec(
        20.0, "liftoff (in takeoff) when the estimated ground force falls below this [N]", 0.0, 10000.0
    ),
    "state_machine.touchdown_compression_m": ParamSpec(
        0.004, "touchdown when the leg is this much shorter than the flight length [m]", 0.0, 0.2
    ),
    "state_machine.bottom_speed_m_s": ParamSpec(
        0.01, "bottom when |trunk rate| is below this ... [m/s] (paper: 0.01)", 0.0, 1.0
    ),
    "state_machine.bottom_dwell_s": ParamSpec(0.004, "... for this long [s]", 0.0, 1.0),
    "state_machine.liftoff_length_m": ParamSpec(
        0.595, "liftoff when the leg has extended to this length [m]", 0.05, 4.0
    ),
    "state_machine.min_flight_s": ParamSpec(
        0.05, "no touchdown is detected sooner than this after liftoff [s]", 0.0, 1.0
    ),
    "state_machine.touchdown_timeout_s": ParamSpec(
        1.0, "stance without a bottom this long: take off anyway [s]", 0.0, 10.0
    ),
    "state_machine.takeoff_timeout_s": ParamSpec(
        0.6, "thrust without liftoff this long: back to the flight VMC [s]", 0.0, 10.0
    ),
    "summit.g_prime_m_s2": ParamSpec(11.0, "g' of eq. 13 for the 'eq13' estimator [m/s^2] (paper: 11)", 0.1, 30.0),
    "summit.rail_online": ParamSpec(
        False,
        "'com': estimate the rail's friction hop by hop from the flight time and the COM's liftoff speed "
        "(else robot.yaml's rail.friction_n)",
    ),
    "summit.rail_friction_std_n": ParamSpec(
        3.0, "summit.rail_online: prior standard deviation of the rail friction [N]", 0.01, 100.0
    ),
    "summit.rail_drift_n": ParamSpec(
        0.2, "summit.rail_online: how much the rail friction may change per hop [N]", 0.0, 100.0
    ),
    "summit.liftoff_speed_std_m_s": ParamSpec(
        0.03, "summit.rail_online: standard deviation of the COM's liftoff speed as measured [m/s]", 1e-4, 1.0
    ),
    "summit.chatter_margin_n": ParamSpec(
        10.0,
        "the unfiltered force rising again by more than this on its way down to the liftoff (a foot that "
        "left and came back): the liftoff dated at the last touch (planner.liftoff_touch_n), as uncertain "
        "as half that interval; where no touch is found, as half the time since the rise [N]",
        0.0,
        1000.0,
    ),
    "forward.enabled": ParamSpec(
        False, "steer the forward speed (a planar boom, sim.planar: hop_height/forward.py): the foot placed "
        "at the neutral point, the stance's angle spring driving the hip; false: the vertical rail"
    ),
    "forward.speed_gain_s": ParamSpec(
        0.0, "Raibert's k: the foot placed this much further ahead per m/s above the target [s] "
        "(metres per m/s; 0: the stance's angle spring does the correcting)", 0.0, 1.0
    ),
    "forward.max_angle_rad": ParamSpec(0.35, "the touchdown angle at most [rad]", 0.01, 1.0),
    "forward.learn_weight": ParamSpec(0.5, "the newest stance's share in the mean stance time (0-1]", 0.01, 1.0),
    "forward.stance_k_nm_per_rad": ParamSpec(
        100.0, "the stance's angle spring [N m/rad]: it holds the compressed leg, which falls without it", 0.0, 500.0
    ),
    "forward.stance_c_nms_per_rad": ParamSpec(4.0, "the stance's angle damper [N m s/rad]", 0.0, 50.0),
    "forward.speed_per_rad_m_s": ParamSpec(
        4.6, "G: the steady speed that one radian of the stance spring's rest angle gives (feed-forward) [m/s]",
        0.1, 100.0
    ),
    "forward.stance_gain_rad_s_per_m": ParamSpec(
        0.05, "k_s: the stance spring's rest angle per m/s of speed error [rad s/m]", 0.0, 5.0
    ),
    "forward.integral_gain_rad_s_per_m": ParamSpec(
        0.15, "k_i: each hop's speed error moves the rest angle this much [rad s/m]", 0.0, 5.0
    ),
    "forward.max_stance_angle_rad": ParamSpec(0.5, "the stance spring's rest angle at most [rad]", 0.01, 1.0),
    "forward.max_speed_m_s": ParamSpec(1.2, "/hop/target_speed accepted within +- this [m/s]", 0.0, 5.0),
    "forward.stick_force_n": ParamSpec(
        50.0, "the flight's speed is taken from the last stance sample with the contact force above this [N] "
        "(below it the unloading foot slides: the hip's rate over the toe read 0.3-0.4 m/s low at 1 m/s); "
        "0: from the sample the liftoff is dated from, the hip's rates at both ends", 0.0, 1000.0
    ),
    "forward.boom_mass_kg": ParamSpec(
        0.5, "the boom's mass moving with the hip in x (its inertia about the pivot over its length squared) [kg]",
        0.0, 100.0
    ),
    "forward.boom_friction_n": ParamSpec(2.0, "the boom's Coulomb friction in x [N]", 0.0, 100.0),
    "forward.foot_radius_m": ParamSpec(
        0.0, "a ball foot's radius [m]: it rolls with the shank, its centre (the toe of the kinematics) "
        "moving by -r dq2 over the ground; 0: a point foot", 0.0, 0.2
    ),
    "summit.timing_floor_s": ParamSpec(
        0.0003, "'com': the least standard deviation of a liftoff's or touchdown's time [s]", 0.0, 0.01
    ),
    "planner.initial_target_m": ParamSpec(0.5, "summit height to hop to before any target arrives [m]", 0.0, 5.0),
    "planner.min_target_m": ParamSpec(
        0.25, "lowest accepted target [m] (further narrowed to what the map reaches)", 0.0, 5.0
    ),
    "planner.max_target_m": ParamSpec(
        1.0, "highest accepted target [m] (further narrowed to what the map reaches)", 0.0, 5.0
    ),
    "planner.adaptation": ParamSpec(
        "rls",
        "what each hop teaches the planner: 'relative' (the map asked for h_d (1 + r)) or "
        "'rls' (recursive least squares on h = a f(k, h_B) + b)",
    ),
    "planner.rls_forgetting": ParamSpec(0.95, "'rls': forgetting factor per hop (1: no forgetting)", 0.5, 1.0),
    "planner.rls_scale_std": ParamSpec(0.1, "'rls': prior standard deviation of the map's scale a", 1e-4, 1.0),
    "planner.rls_noise_m": ParamSpec(
        0.01, "'rls': how much a hop's measured height scatters around the corrected map [m]", 1e-4, 1.0
    ),
    "planner.rls_h_b_slope_std": ParamSpec(
        0.5,
        "'rls': prior standard deviation of the slope c of the correction in the bottom height [m/m]; 0: h = a f + b",
        0.0,
        10.0,
    ),
    "planner.rls_h_b_ref_m": ParamSpec(0.31, "'rls': the bottom height h_ref the slope is counted from [m]", 0.0, 1.0),
    "planner.rls_offset_std_m": ParamSpec(0.05, "'rls': prior standard deviation of the map's offset b [m]", 1e-4, 1.0),
    "planner.estimator": ParamSpec(
        "asymmetric",
        "summit estimator: 'asymmetric' (the trunk on a ballistic arc, rail friction up and down), 'com' (the leg's "
        "centre of mass on it: hop_height/flight_arc.py) or 'eq13'",
    ),
    "planner.correction_gain": ParamSpec(
        0.8, "gain of the per-hop relative correction of the map (0: open loop)", 0.0, 1.0, True
    ),
    "planner.max_correction_ratio": ParamSpec(0.5, "largest |relative correction| of the map", 0.0, 2.0, True),
    "planner.outlier_m": ParamSpec(0.1, "a hop this far from its target is not learned from [m]", 0.0, 5.0, True),
    "planner.flight_check_ratio": ParamSpec(
        0.3,
        "a hop whose summit from the flight time and from the liftoff speed (v^2 / "
        "2 g_up) differ by more than this fraction landed elsewhere than it took "
        "off (the ground moved): not learned from; 0: no check",
        0.0,
        10.0,
        True,
    ),
    "planner.liftoff_rate_drop_m_s": ParamSpec(
        0.2,
        "the foot has left the ground when the hip's rate relative to the toe "
        "falls this far below the ballistic continuation of the last stance "
        "sample (the flight VMC pulls it up) [m/s]",
        1e-3,
        100.0,
        True,
    ),
    "planner.down_summit_m": ParamSpec(
        0.05, "a hop whose summit estimate is below this is no hop (the leg is down) [m]", 0.0, 1.0
    ),
    "planner.down_hops": ParamSpec(
        3, "this many such hops in a row: the planner stops (phase stopped, the run ends)", 1.0, 100.0
    ),
    "planner.disturbed_gap_s": ParamSpec(
        0.01,
        "a hop with a joint-state interval longer than this in its stance or at its "
        "touchdown or liftoff (the drives held a set point that long: a stalled loop, "
        "a late SYNC) is disturbed, and so is the hop that lands from it: flagged in "
        "/hop/hop_report, not learned from [s]",
        1e-4,
        10.0,
        True,
    ),
    "planner.liftoff_search_s": ParamSpec(
        0.012,
        "how long after the liftoff decision that drop is looked for; without one "
        "the liftoff is where the force ran out [s]",
        0.0,
        1.0,
        True,
    ),
    "planner.liftoff_level_s": ParamSpec(
        0.01,
        "the force estimate's level in the flight (joint friction and link inertia the model lacks): the "
        "median of its values from the second sample after the liftoff decision up to this after it, which "
        "a bouncing foot's last touch is measured from (planner.liftoff_touch_n); the search waits that "
        "long [s]",
        0.0,
        1.0,
        True,
    ),
    "planner.liftoff_touch_n": ParamSpec(
        5.0,
        "where the force bounced on its way down (summit.chatter_margin_n), the foot's last touch is in the "
        "last interval whose unfiltered value is this far above the flight's level [N]",
        0.0,
        1000.0,
        True,
    ),
    "planner.liftoff_fit_samples": ParamSpec(
        5,
        "unfiltered force values in the line whose zero says when the force ran out (before the flight "
        "current arrived)",
        2,
        100,
        True,
    ),
    "planner.height_map_form": ParamSpec(
        "grid",
        "which form of the height map file solves for k: 'grid' (the simulated "
        "heights, bilinear) or 'quadratic' (the paper's eq. 17)",
    ),
    "planner.height_map_file": ParamSpec("", "height map file; empty: height_map.yaml in config/"),
    "planner.publish_tick": ParamSpec(
        False, "publish /hop/planner/tick after each sample (the launcher sets it for a lockstep simulator)"
    ),
    "record.output": ParamSpec("", "the bag folder to create; empty: hop_<YYYYmmdd_HHMMSS> in the working folder"),
    "record.storage": ParamSpec("mcap", "'mcap' or 'sqlite3'"),
    "record.topics": ParamSpec(
        ["/joint_states", "/hop/", "/diagnostics"], "topic names, or prefixes ending in '/' (matched as topics appear)"
    ),
    "record.flush_period_s": ParamSpec(
        0.5,
        "the bag is flushed to the disk this often: what was received is on the disk at most this much later [s]",
        0.01,
        60.0,
    ),
    "record.discovery_period_s": ParamSpec(
        0.5, "the graph is searched for new matching topics this often [s]", 0.05, 60.0
    ),
    "record.queue_depth": ParamSpec(
        1000.0, "subscription depth per topic: the bursts the recorder absorbs", 1.0, 100000.0
    ),
    "record.lockstep": ParamSpec(
        False,
        "join a lockstep simulator: ack each step on /hop/record/ack once its messages are taken (the launchers "
        "set it with --lockstep)",
    ),
    "record.lockstep_topics": ParamSpec(
        [
            "/joint_states",
            "/hop/current_cmd",
            "/hop/leg_state",
            "/hop/planner/tick",
            "/hop/sim/truth",
            "/hop/contact_force",
        ],
        "lockstep: the per-step topics whose every message must be taken before the ack",
    ),
}
