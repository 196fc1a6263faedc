"""The simulator's and the emulated drives' parameters (sim.yaml, emulated_drives.yaml), one declaration
each (hop_vmc.parameters.ParamSpec). Pure data.
"""

from __future__ import annotations

from hop_vmc.parameters import ParamSpec

SPECS: dict[str, ParamSpec] = {
    "ground.height_m": ParamSpec(
        0.0, "initial ground height [m] (changed live on /hop/sim/ground_height)", -10.0, 10.0
    ),
    "ground.stiffness_n_per_m": ParamSpec(100000.0, "ground stiffness [N/m]", 1.0, 1e8),
    "ground.damping_ns_per_m": ParamSpec(300.0, "ground damping [N s/m]", 0.0, 1e6),
    "ground.tangential_stiffness_n_per_m": ParamSpec(
        100000.0, "tangential stiffness of the foot's contact [N/m]", 0.0, 1e8
    ),
    "ground.tangential_damping_ns_per_m": ParamSpec(
        300.0, "tangential damping of the foot's contact [N s/m]", 0.0, 1e6
    ),
    "ground.friction_coefficient": ParamSpec(1.0, "Coulomb friction coefficient of the foot on the ground", 0.0, 10.0),
    "sim.dt_s": ParamSpec(0.0001, "internal integration step [s]", 1e-6, 1e-3),
    "sim.initial_hip_height_m": ParamSpec(
        0.8, "hip height above the ground at start [m] (dropped from there)", 0.1, 5.0
    ),
    "sim.initial_leg_length_m": ParamSpec(0.5, "leg length at start [m]", 0.05, 4.0),
    "sim.encoder_counts_per_rev": ParamSpec(
        524288.0, "encoder resolution at the joint [counts/rev]; 0 = none", 0.0, 1e9
    ),
    "sim.encoder_noise_rad": ParamSpec(0.0, "standard deviation of the joint angle noise [rad]", 0.0, 1.0),
    "sim.velocity_noise_rad_s": ParamSpec(0.0, "standard deviation of the joint velocity noise [rad/s]", 0.0, 10.0),
    "sim.clock_mode": ParamSpec(
        "lockstep", "'realtime' (wall clock, 500 Hz) or 'lockstep' (publishes /clock, waits for each command)"
    ),
    "sim.lockstep_timeout_s": ParamSpec(
        5.0, "lockstep: wall time to wait for a command, tick or ack before stepping without it [s]", 0.001, 10.0
    ),
    "sim.lockstep_wait_for_planner": ParamSpec(True, "lockstep: also wait for the planner's tick of each step"),
    "sim.start_after_nodes": ParamSpec(
        "",
        "hold the start until each node of this comma-separated list (the recorder, the "
        "scenario) subscribes to /hop/sim/truth; empty: no wait (the launcher sets it)",
    ),
    "sim.lockstep_wait_for_recorder": ParamSpec(
        False,
        "lockstep: also wait for the recorder's ack of each step on "
        "/hop/record/ack, past sim.lockstep_timeout_s as long as the recorder "
        "is in the graph (the launcher sets it with --record)",
    ),
    "sim.command_delay_periods": ParamSpec(
        0,
        "control periods of delay added to each current command beyond the one of the loop (a slow bus or drive; "
        "make robustness tries 1)",
        0.0,
        50.0,
    ),
    "sim.effort_viscous_friction_nms_per_rad": ParamSpec(
        0.35,
        "viscous friction the driver's actuator model subtracts when it reports the effort [N m s/rad] (robot.yaml's)",
        0.0,
        100.0,
    ),
    "sim.effort_static_friction_nm": ParamSpec(
        1.5,
        "static friction the driver's actuator model subtracts when it reports the effort [N m] (robot.yaml's)",
        0.0,
        100.0,
    ),
    "sim.seed": ParamSpec(1.0, "seed of the sensor noise", 0.0, 2.0**31),
    "sim.fall_height_m": ParamSpec(0.2, "hip below this height above the ground counts as a fall [m]", 0.0, 2.0),
    "sim.engine": ParamSpec(
        "hop",
        "the plant's integrator: 'hop' (hop_sim.dynamics, the penalty ground of ground.*) or 'mujoco' (MuJoCo's "
        "leg with its own soft contact, mujoco.*: a plant the project did not write)",
    ),
    "sim.planar": ParamSpec(
        False, "the trunk on a planarizing boom (hop_sim/planar.py: it moves in x too, held level; boom.*) "
        "instead of the vertical rail (hop_sim.dynamics' leg, or MuJoCo's with a slide joint in x)"
    ),
    "boom.mass_kg": ParamSpec(0.5, "sim.planar: the boom's inertia about its pivot over its length squared [kg]",
                              0.0, 100.0),
    "boom.weight_n": ParamSpec(4.905, "sim.planar: the part of the boom's weight the hip carries [N] "
                               "(0: counterweighted)", 0.0, 1000.0),
    "boom.friction_n": ParamSpec(2.0, "sim.planar: the boom's Coulomb friction in x [N]", 0.0, 100.0),
    "boom.friction_velocity_eps_m_s": ParamSpec(
        0.01, "sim.planar: the speed over which the boom friction's sign turns (tanh) [m/s]", 1e-5, 1.0
    ),
    "mujoco.foot_radius_m": ParamSpec(0.025, "sim.engine mujoco: radius of the rubber ball foot [m]", 0.001, 0.2),
    "mujoco.contact_timeconst_s": ParamSpec(
        0.005, "sim.engine mujoco: the foot contact's solref time constant [s] (at least 2 sim.dt_s)", 1e-4, 1.0
    ),
    "mujoco.contact_dampratio": ParamSpec(
        1.0, "sim.engine mujoco: the foot contact's solref damping ratio", 0.01, 10.0
    ),
    "mujoco.contact_solimp": ParamSpec(
        [0.9, 0.95, 0.001], "sim.engine mujoco: the foot contact's solimp (d0, dwidth, width [m])"
    ),
    "mujoco.passive_damping_nms_per_rad": ParamSpec(
        0.01, "sim.engine mujoco: damping of the knee and elbow hinges [N m s/rad]", 0.0, 10.0
    ),
    "mujoco.friction_timeconst_s": ParamSpec(
        0.002,
        "sim.engine mujoco: time constant of the dry friction of the rail and the hinges (solreffriction) [s]; "
        "below about g times it the friction is no longer Coulomb's",
        1e-4,
        0.1,
    ),
    "emulator.inertia_kgm2": ParamSpec(0.05, "emulated joint inertia [kg m^2]", 1e-6, 100.0),
    "emulator.viscous_nms_per_rad": ParamSpec(0.35, "emulated joint viscous friction [N m s/rad]", 0.0, 100.0),
    "emulator.static_nm": ParamSpec(1.5, "emulated joint static friction [N m]", 0.0, 100.0),
    "emulator.load_stiffness_nm_per_rad": ParamSpec(
        20.0, "emulated load spring back to the start pose [N m/rad]", 0.0, 1e4
    ),
    "emulator.rated_torque_nm": ParamSpec(
        0.0,
        "emulated drive's motor rated torque 0x6076 [N m], motor side; 0: torque constant x rated current",
        0.0,
        100.0,
    ),
    "emulator.max_torque_permille": ParamSpec(
        0.0,
        "emulated drive's max torque 0x6072 [per mille of 0x6076]; 0: what actuator.max_current_a gives",
        0.0,
        10000.0,
    ),
    "emulator.enable_delay_s": ParamSpec(
        0.01, "emulated drive: switched on -> operation enabled takes this long [s]", 0.0, 1.0
    ),
    "emulator.fault_reaction_s": ParamSpec(
        0.004, "emulated drive: 'fault reaction active' this long before Fault [s]", 0.0, 1.0
    ),
    "emulator_initial_rad": ParamSpec([0.7754, -0.7754], "start angles of the emulated joints [rad]"),
}
