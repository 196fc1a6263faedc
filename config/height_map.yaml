# Written by hop-calibrate; do not edit by hand, run `make calibrate`.
# h = p0 + p1 k + p2 h_B + p3 k^2 + p4 k h_B + p5 h_B^2  (paper eq. 17), k [N/m], h_B, h [m]
hop_planner:
  ros__parameters:
    height_map:
      coefficients:
      - 0.7904632996254874
      - 0.001258558784653776
      - -4.139199660180787
      - -1.8781020270700056e-07
      - -0.0004910902902105991
      - -0.14823319361966933
      r_squared: 0.9984502737366909
      rms_residual_m: 0.010216297847211633
      max_residual_m: 0.0632232069685792
      k_range_n_per_m:
      - 1000.0
      - 2500.0
      h_b_range_m:
      - 0.25
      - 0.36
      samples: 5000
provenance:
  tool: hop-calibrate
  written_utc: '2026-12-16T13:43:32+00:00'
  robot_file: /work/main/config/robot.yaml
  calibration_file: /work/main/config/calibration.yaml
  simulations: 5000
  failed_takeoffs: 0
  wall_time_s: 25.71
  grid:
    k_n_per_m:
    - 1000.0
    - 2500.0
    - 100
    h_b_m:
    - 0.25
    - 0.36
    - 50
  model:
    trunk_mass_kg: 4.5
    foot_mass_kg: 0.05
    gravity_m_s2: 9.81
    rail_friction_n: 6.2
    control_period_s: 0.002
    leg:
      l1_m: 0.35
      l2_m: 0.35
      l3_m: 0.35
      l4_m: 0.285
      min_length_m: 0.22
      max_length_m: 0.66
      max_angle_rad: 0.6
    links:
      thigh_kg: 0.25
      thigh_com_m: 0.175
      thigh_inertia_kgm2: 0.00255
      shank_kg: 0.2
      shank_com_m: 0.0325
      shank_inertia_kgm2: 0.00672
      crank_kg: 0.1
      crank_com_m: 0.1425
      crank_inertia_kgm2: 0.000677
      coupler_kg: 0.1
      coupler_com_m: 0.175
      coupler_inertia_kgm2: 0.00102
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
    liftoff_force_n: 20.0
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
    - 0.13792846499888844
    - 1.4009247942162428
    paper_map_m:
    - 0.15640000000000032
    - 1.5707499999999996
    quadratic_r_squared: 0.9963397058911231
