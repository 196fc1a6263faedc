# Offline calibration of the height map (hop-calibrate): the grid of simulated takeoffs.
# The grid covers where the robot operates: bottom heights reached when landing from 0.3-0.7 m hops
# with the flight VMC, and stiffnesses that reach those heights. The quadratic of eq. 17 fits
# this region with R^2 = 0.998 (0.25-0.33 m: 0.999, but the first hops after a 0.3 m target land
# their bottom at 0.33-0.35 m); over the paper's wider k = 1000-2500 N/m, h_B = 0.25-0.40 m our
# torque-limited model departs from a quadratic (docs/model.md, "Height map").
hop_calibrate:
  ros__parameters:
    grid:
      k_min_n_per_m: 800.0         # the planner's takeoff_vmc.min_k_n_per_m: the grid form then needs no extrapolation in k
      k_max_n_per_m: 2500.0
      k_count: 100
      h_b_min_m: 0.25
      h_b_max_m: 0.36
      h_b_count: 50
    paper_domain:                  # also simulated, for the comparison in the report
      k_min_n_per_m: 1000.0
      k_max_n_per_m: 2500.0
      h_b_min_m: 0.25
      h_b_max_m: 0.40
    integration:
      dt_s: 2.5e-5                 # 0.1 ms left the summit heights 1.5-2 mm below a converged solve_ivp (make bench)
      flight_dt_s: 2.0e-4          # once the foot is off the ground: velocity Verlet, no stiff contact to resolve
      max_time_s: 2.0
    ground:
      height_m: 0.0
      stiffness_n_per_m: 100000.0
      damping_ns_per_m: 300.0
      tangential_stiffness_n_per_m: 100000.0
      tangential_damping_ns_per_m: 300.0
      friction_coefficient: 1.0
