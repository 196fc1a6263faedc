# Written by hop-calibrate; do not edit by hand, run `make calibrate`.
# h = p0 + p1 k + p2 h_B + p3 k^2 + p4 k h_B + p5 h_B^2  (paper eq. 17), k [N/m], h_B, h [m]
hop_planner:
  ros__parameters:
    height_map:
      coefficients:
      - 0.7301099647952919
      - 0.0012675921773741064
      - -4.065643801087431
      - -2.0732389584014916e-07
      - -0.0002778139482541414
      - -0.724297477578816
      r_squared: 0.999077810259377
      rms_residual_m: 0.007170968798453045
      max_residual_m: 0.035378640345487655
      k_range_n_per_m:
      - 1000.0
      - 2500.0
      h_b_range_m:
      - 0.25
      - 0.33
      samples: 5000
provenance:
  tool: hop-calibrate
  written_utc: '2026-12-13T23:15:01+00:00'
  robot_file: /work/main/config/robot.yaml
  calibration_file: /work/main/config/calibration.yaml
  simulations: 5000
  failed_takeoffs: 0
  wall_time_s: 27.5
  grid:
    k_n_per_m:
    - 1000.0
    - 2500.0
    - 100
    h_b_m:
    - 0.25
    - 0.33
    - 50
  model:
    trunk_mass_kg: 5.2
    foot_mass_kg: 0.2
    gravity_m_s2: 9.81
    rail_friction_n: 6.5
    control_period_s: 0.002
    leg:
      l1_m: 0.35
      l2_m: 0.35
      l3_m: 0.35
      l4_m: 0.285
      min_length_m: 0.22
      max_length_m: 0.66
      max_angle_rad: 0.6
    actuator:
      gear_ratio: 31.0
      torque_constant_nm_per_a: 0.1
      max_current_a: 40.0
      rated_current_a: 15.0
      max_torque_nm: 124.0
      rotor_inertia_kgm2: 3.0e-05
      viscous_friction_nms_per_rad: 0.35
      static_friction_nm: 1.5
      friction_velocity_eps_rad_s: 0.05
      static_friction_compensation: 1.0
      viscous_friction_compensation: 0.0
  takeoff:
    takeoff_length_m: 0.6
    takeoff_damping_ns_per_m: 0.0
    flight_length_m: 0.5
    flight_k_n_per_m: 1000.0
    flight_c_ns_per_m: 30.0
    angle_k_nm_per_rad: 100.0
    angle_c_nms_per_rad: 4.0
    liftoff_length_m: 0.595
    dt_s: 2.5e-05
    max_time_s: 2.0
  ground:
    height_m: 0.0
    stiffness_n_per_m: 100000.0
    damping_ns_per_m: 300.0
    tangential_stiffness_n_per_m: 100000.0
    tangential_damping_ns_per_m: 300.0
    friction_coefficient: 1.0
  paper_domain:
    ours_m:
    - 0.11951823126276395
    - 1.371615130648309
    paper_map_m:
    - 0.15640000000000032
    - 1.5707499999999996
    quadratic_r_squared: 0.9964988495967887
