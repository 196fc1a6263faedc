"""CANopen CiA 402 driver for the two Elmo drives of the leg."""
