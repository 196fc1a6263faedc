# The recorder (hop-record, in hop_height): which topics go into the bag and how it is written.
/**:
  ros__parameters:
    record:
      output: ""                          # the bag folder to create; empty: hop_<YYYYmmdd_HHMMSS> here
      storage: "mcap"                     # "mcap" (default of ros2 bag in Jazzy) or "sqlite3"
      # exact topic names, or prefixes that end in "/" (every topic below them, found as they appear)
      topics: ["/joint_states", "/hop/", "/diagnostics"]
      flush_period_s: 0.5                 # what was received is on the disk at most this much later
      discovery_period_s: 0.5             # how often the graph is searched for new matching topics
      queue_depth: 1000.0                 # subscription depth per topic: bursts the recorder absorbs
      lockstep: false                     # join a lockstep simulator's steps (the launchers set it with --lockstep)
      # the messages every lockstep step publishes; the sim steps on only when each is in the bag's queue
      lockstep_topics: ["/joint_states", "/hop/current_cmd", "/hop/leg_state", "/hop/planner/tick", "/hop/sim/truth",
                        "/hop/contact_force"]
