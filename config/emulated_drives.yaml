# The emulated drives (hop_sim.emulator, hop_sim.emulated_bus): what each drive turns when no leg is
# behind it (hop_sim emulated_driver_node, hop-emulated-drives without --physics). The drives
# themselves, their encoders, polarity and zero offsets are the robot's: driver.yaml.
/**:
  ros__parameters:
    emulator:                          # the joint behind each emulated drive
      inertia_kgm2: 0.05
      viscous_nms_per_rad: 0.35
      static_nm: 1.5
      load_stiffness_nm_per_rad: 20.0  # a stance-like load pulling back to the start pose
      rated_torque_nm: 0.0             # 0x6076 [N m, motor side]; 0: torque constant x rated current (1.5 N m)
      max_torque_permille: 0.0         # 0x6072 [per mille of 0x6076]; 0: what max_current_a gives
      enable_delay_s: 0.01             # enable operation -> operation enabled (an Elmo's commutation, brake)
      fault_reaction_s: 0.004          # "fault reaction active" (motor off) before Fault
    emulator_initial_rad: [0.7754, -0.7754]   # leg length 0.5 m, vertical
