# hop-identify (hop_height/identify.py, hop_sim/identify_sim.py): the simulation-based correction
# of the least-squares estimates and their standard errors (docs/identification.md).
hop_identify:
  ros__parameters:
    correction:
      replicates: 4                  # simulated runs like the recorded ones per iteration (noise seeds)
      iterations: 2                  # theta = theta_raw - bias(theta), from theta_raw
      ground_stiffness_factor: 10.0  # the real ground's stiffness within this factor of calibration.yaml's (1e4-1e6 N/m around 1e5)
      seed: 1000                     # of the first simulated run's sensor noise
