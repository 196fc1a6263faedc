"""Hopping height planner: state machine, summit estimator, height map and the planner node."""
