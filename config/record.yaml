# The recorder (hop-record, in hop_height): which topics go into the bag and how it is written. The
# rest (flush and discovery periods, queue depth, the lockstep's topics) keeps its declared default:
# docs/parameters.md.
/**:
  ros__parameters:
    record:
      output: ""                          # the bag folder to create; empty: hop_<YYYYmmdd_HHMMSS> here
      storage: "mcap"                     # "mcap" (default of ros2 bag in Jazzy) or "sqlite3"
      # exact topic names, or prefixes that end in "/" (every topic below them, found as they appear)
      topics: ["/joint_states", "/hop/", "/diagnostics"]
