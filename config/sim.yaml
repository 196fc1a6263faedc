# The simulated plant (hop_sim). Deliberately NOT what the controller believes (robot.yaml):
# 10 % more trunk mass and 30 % more friction everywhere, as a test of the height control.
/**:
  ros__parameters:
    joints: ["joint1", "joint2"]
    control_period_s: 0.002
    leg: {l1_m: 0.35, l2_m: 0.35, l3_m: 0.35, l4_m: 0.285, min_length_m: 0.22, max_length_m: 0.66, max_angle_rad: 0.6}
    mass:
      trunk_kg: 4.95                   # robot.yaml 4.5 kg + 10 %
      foot_kg: 0.05
    links:                             # as robot.yaml (the robustness sweep varies them: make robustness)
      thigh_kg: 0.25
      thigh_com_m: 0.175
      thigh_inertia_kgm2: 0.00255
      shank_kg: 0.20
      shank_com_m: 0.0325
      shank_inertia_kgm2: 0.00672
      crank_kg: 0.10
      crank_com_m: 0.1425
      crank_inertia_kgm2: 0.000677
      coupler_kg: 0.10
      coupler_com_m: 0.175
      coupler_inertia_kgm2: 0.00102
    gravity_m_s2: 9.81
    rail:
      friction_n: 8.06                 # 6.2 N + 30 %
      friction_velocity_eps_m_s: 0.01
    actuator:
      gear_ratio: 31.0
      torque_constant_nm_per_a: 0.1
      max_current_a: 40.0
      rated_current_a: 15.0
      max_torque_nm: 124.0
      rotor_inertia_kgm2: 3.0e-5
      viscous_friction_nms_per_rad: 0.455   # 0.35 + 30 %
      static_friction_nm: 1.95              # 1.5 + 30 %
      friction_velocity_eps_rad_s: 0.05
      static_friction_compensation: 0.0     # the plant compensates nothing
      viscous_friction_compensation: 0.0
    ground:
      height_m: 0.0
      stiffness_n_per_m: 100000.0
      damping_ns_per_m: 300.0
      tangential_stiffness_n_per_m: 100000.0
      tangential_damping_ns_per_m: 300.0
      friction_coefficient: 1.0
    mujoco:                            # sim.engine "mujoco" only (ground.* then gives the friction coefficient alone)
      foot_radius_m: 0.025             # a rubber ball foot; the ground height is where its centre touches
      contact_timeconst_s: 0.005       # MuJoCo's soft contact: solref (time constant, damping ratio), solimp
      contact_dampratio: 1.0
      contact_solimp: [0.9, 0.95, 0.001]
      passive_damping_nms_per_rad: 0.01   # knee and elbow hinges
      friction_timeconst_s: 0.002      # dry friction (rail, hinges) as MuJoCo's soft constraint: Coulomb above ~0.02 m/s
    boom:                              # sim.planar only: the planarizing boom at the hip (hop_sim/planar.py)
      mass_kg: 0.5                     # its inertia about its pivot over its length squared
      weight_n: 4.905                  # the part of its weight the hip carries (0: counterweighted)
      friction_n: 2.0                  # Coulomb friction in x
      friction_velocity_eps_m_s: 0.01
    sim:
      planar: false                    # true: the trunk on the boom (moves in x too), planner forward.enabled with it
      engine: "hop"                    # the plant: "hop" (hop_sim.dynamics) or "mujoco" (MuJoCo's leg, hop_sim/mujoco_plant.py)
      dt_s: 1.0e-4                     # internal integration step
      initial_hip_height_m: 0.8        # dropped from here at start, leg at the flight length
      initial_leg_length_m: 0.5
      encoder_counts_per_rev: 524288.0   # 19-bit absolute encoder at the joint; 0 = no quantisation
      encoder_noise_rad: 0.0           # std of white noise on the joint angles
      velocity_noise_rad_s: 0.0
      clock_mode: "lockstep"           # or "realtime" (wall clock at 500 Hz)
      lockstep_timeout_s: 5.0          # wall time to wait for each step's command, tick or ack before going on: only for a dead node (a loaded 2-core machine stalls for 50-100 ms, a heavily loaded one for seconds)
      lockstep_wait_for_planner: true  # also wait for the planner's tick, so its VMC target is in time
      effort_viscous_friction_nms_per_rad: 0.35   # the effort in /joint_states is what the driver reports: the torque
      effort_static_friction_nm: 1.5              # from the current through robot.yaml's actuator model, not the plant's
      fall_height_m: 0.2               # hip this low above the ground: the leg has collapsed
