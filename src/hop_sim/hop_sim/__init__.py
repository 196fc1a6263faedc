"""Simulator of the leg on its rail (drop-in for the driver) and the height-map calibration."""
