# What the controller believes about the robot (VMC node, planner node, calibration).
# ROS 2 parameter-file format: the `/**` section applies to every node that loads this file.
# Sources: link lengths, gear ratio, peak torque, control period and g' are from the paper
# (Controllable Height Hopping of a Parallel Legged Robot, sections 2, 3.2, 5.1). Everything the
# paper does not state is an engineering estimate, with its reasoning next to it; see docs/model.md.
/**:
  ros__parameters:
    joints: ["joint1", "joint2"]
    control_period_s: 0.002            # paper: 2 ms control period over CAN
    leg:
      l1_m: 0.35                       # thigh, driven by joint1 (paper: L1)
      l2_m: 0.35                       # shank, parallel to the crank of joint2 (paper: L2)
      l3_m: 0.35                       # coupler, parallel to the thigh (paper: L3 = L1)
      l4_m: 0.285                      # crank of joint2 = knee-to-coupler distance on the shank (paper: L4)
      min_length_m: 0.22               # folded limit used by the controller (links 0.35 m, keep knees clear)
      max_length_m: 0.66               # strictly below l1+l2 = 0.70 m, where J_P is singular
      max_angle_rad: 0.6               # |leg angle| from the downward vertical accepted as a target
    mass:
      trunk_kg: 4.5                    # trunk at the hip: the paper's 5.2 kg leg less the links and the foot below
      foot_kg: 0.05                    # estimate: aluminium toe with its rubber ball (a point mass at the toe)
    # The links as rigid bodies (hop_sim/dynamics.py, hop_height/contact.py). Estimates, as the paper
    # gives only the total: carbon tubes with aluminium ends as slender rods (inertia m L^2/12 about
    # the COM); with the trunk and the foot 5.2 kg on the rail, the paper's mass. COMs: thigh mid-link;
    # shank 0.0325 m below the knee (its 0.285 m extension behind the knee balances most of it);
    # crank mid-link; coupler mid-link. Identify them on the robot (docs/driver.md, "Running on the robot").
    links:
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
      friction_n: 6.2                  # Coulomb friction of the guide rail; gives g' = g + f/m = 9.81 + 6.2/5.2 = 11.0 m/s^2 (paper 5.1)
      friction_velocity_eps_m_s: 0.01  # smoothing of sign(v) in tanh(v/eps)
    actuator:
      gear_ratio: 31.0                 # paper: harmonic drive 1:31
      torque_constant_nm_per_a: 0.1    # motor side; 31 * 0.1 * 40 A = 124 N m (paper's peak torque)
      max_current_a: 40.0              # peak phase current of the drive setting
      rated_current_a: 15.0            # continuous current (for diagnostics and soft limits)
      max_torque_nm: 124.0             # paper: 124 N m peak output torque
      rotor_inertia_kgm2: 3.0e-5       # motor side, rotor + wave generator (estimate); 31^2 * 3e-5 = 0.029 kg m^2 at the joint
      viscous_friction_nms_per_rad: 0.35  # output side (B in eq. 3), harmonic-drive damping (estimate, tuned so the map matches the paper's range)
      static_friction_nm: 1.5          # output side (S in eq. 1), paper Fig. 2b shows an offset of this order
      friction_velocity_eps_rad_s: 0.05
      static_friction_compensation: 1.0   # fraction of S the controller adds to its current (paper eq. 4: tau_S = C i + f_S)
      viscous_friction_compensation: 0.0  # fraction of B*qdot the controller adds
    vmc:
      angle_stiffness_nm_per_rad: 100.0   # torsional spring keeping the leg vertical (estimate)
      angle_damping_nms_per_rad: 4.0
      latency_compensation: true       # a late answer acts on the leg as it will be (hop_vmc.vmc.command_lead_s); false: as sampled
      max_command_lead_s: 0.006        # at most 3 periods ahead: beyond, the rates as sampled are no guide (an impact changes them in a few ms)
    flight_vmc:                        # paper 5.2: flight and touchdown VMC
      leg_length_m: 0.5
      k_length_n_per_m: 1000.0
      c_length_ns_per_m: 30.0
    takeoff_vmc:                       # paper 5.2: takeoff VMC; k comes from the height map
      leg_length_m: 0.6
      c_length_ns_per_m: 0.0
      min_k_n_per_m: 800.0
      max_k_n_per_m: 3000.0
    contact:                           # the toe's ground force from joints and currents (hop_height/contact.py)
      estimate: true                   # true: touchdown and liftoff from the estimated ground force; false: from the leg length (the paper's rule)
      filter_hz: 60.0                  # first-order low-pass of the estimate
      identify_link_scale: true        # learn how heavy the links really are from the flights (the estimate must read zero there); false: robot.yaml's links as they are
    state_machine:
      touchdown_force_n: 40.0          # touchdown when the estimated vertical ground force exceeds this (weight ~51 N)
      liftoff_force_n: 20.0            # liftoff (in takeoff) when the unfiltered estimate falls below this (joint friction the model lacks leaves +-12 N in flight)
      touchdown_compression_m: 0.004   # without an estimate: touchdown when l < flight length - this
      bottom_speed_m_s: 0.01           # paper 4.2: |toe velocity| below 0.01 m/s ...
      bottom_dwell_s: 0.004            # ... for this long
      liftoff_length_m: 0.595          # liftoff when the leg has extended to this length
      min_flight_s: 0.05               # ignore touchdown right after liftoff (leg still oscillating)
      touchdown_timeout_s: 1.0         # no bottom found: take off anyway
      takeoff_timeout_s: 0.6           # no liftoff: give up thrust, back to flight VMC
    summit:
      g_prime_m_s2: 11.0               # paper 5.1: equivalent deceleration on the rail
      rail_online: false               # learn the rail's friction from flight time and liftoff speed: off: the speed reads low where the ground is compliant (0.04 m/s on the nominal plant), the summits 2-5 mm high with it (docs/summit.md)
      timing_floor_s: 0.0003           # the least standard deviation of a liftoff's or touchdown's time (the summit's standard error)
      chatter_margin_n: 10.0           # the unfiltered force rising again by this on its way down to the liftoff: the foot left and came back, its last touch anywhere since (MuJoCo's ball foot; velocity noise scatters it by ~6 N)
    forward:                           # forward speed on a planar boom (issue 25; hop_height/forward.py)
      enabled: false                   # true with a boom (sim.planar): the foot at the neutral point, the stance's angle spring driving the hip
      speed_gain_s: 0.0                # Raibert's k on the foot placement [m per m/s]; 0: the stance spring corrects
      max_angle_rad: 0.35              # the touchdown angle at most
      learn_weight: 0.5                # the newest stance's share in the mean stance time
      stance_k_nm_per_rad: 100.0       # the stance's angle spring (the compressed leg falls without it)
      stance_c_nms_per_rad: 4.0
      speed_per_rad_m_s: 4.6           # G: steady speed per radian of the stance spring's rest angle (feed-forward)
      stance_gain_rad_s_per_m: 0.05    # k_s: rest angle per m/s of speed error
      integral_gain_rad_s_per_m: 0.15  # k_i: each hop's speed error moves the rest angle this much
      max_stance_angle_rad: 0.5        # the rest angle at most
      max_speed_m_s: 1.2               # /hop/target_speed accepted within +- this
      stick_force_n: 50.0              # the flight's speed from the last stance sample loaded above this (the unloading foot slides); 0: from the liftoff's sample
      boom_mass_kg: 0.5                # the boom's mass moving with the hip in x (inertia about the pivot / length^2)
      boom_friction_n: 2.0             # the boom's Coulomb friction in x
      foot_radius_m: 0.0               # a ball foot rolls with the shank (its centre moves by -r dq2); 0: a point foot
    vmc_limits:                        # the VMC node rejects targets above these
      max_k_length_n_per_m: 5000.0
      max_c_length_ns_per_m: 200.0
      max_k_angle_nm_per_rad: 500.0
      max_c_angle_nms_per_rad: 50.0
    planner:
      initial_target_m: 0.5
      min_target_m: 0.25               # narrowed further to what the height map reaches
      max_target_m: 1.0
      estimator: "asymmetric"          # summit estimator: "asymmetric" (the trunk on a ballistic arc, g_up, g_down from the rail model), "com" (the leg's centre of mass on it: exact with the physical liftoff, but the dated one is late and the trunk's +1 mm offsets part of that: docs/summit.md) or "eq13"
      adaptation: "rls"                # what each hop teaches: "rls" (a f + b, hop_height/adaptation.py) or "relative" (h_d (1 + r), gain below; gain 0: the paper's open loop)
      correction_gain: 0.8             # online relative correction of the map per hop (0 = the paper's open loop)
      max_correction_ratio: 0.5        # |r| at most: the map is asked for h_d (1 + r)
      outlier_m: 0.1                   # a hop this far from its target (unchanged) is not learned from, the first one in a row (ground moved)
      flight_check_ratio: 0.3          # summits from the flight time and from the liftoff speed differ by more: the ground moved, not learned from (the speed's reads 4-11 % high)
      liftoff_rate_drop_m_s: 0.2       # the foot is off when the hip's rate relative to the toe falls this far below the ballistic (the flight VMC's pull: ~0.5 m/s per 2 ms; stance noise < 0.13)
      disturbed_gap_s: 0.01            # a joint-state interval this long in a stance or at a touchdown or liftoff (5 periods: the drives held a set point, a stalled loop): that hop and the next flagged, not learned from (5-7 ms, a late SYNC or two, is common on a loaded machine and harmless: with 5 ms the first hops of a run were not learned from and stayed 8 cm low)
      rls_forgetting: 0.95             # "rls": forgetting factor per hop
      rls_scale_std: 0.1               # "rls": prior standard deviation of the scale a
      rls_offset_std_m: 0.05           # "rls": prior standard deviation of the offset b [m]
      rls_noise_m: 0.01                # "rls": how much a hop's measured height scatters [m]
      rls_h_b_slope_std: 0.5           # "rls": prior standard deviation of the slope c in h = a f + b + c (h_B - h_ref) [m/m]
      rls_h_b_ref_m: 0.31              # "rls": h_ref, where the bottom usually is [m]
