"""Virtual model control of the parallel leg: kinematics, actuator model, VMC law and the VMC node."""
