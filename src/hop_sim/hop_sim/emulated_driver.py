"""The CAN driver node with two emulated drives on a virtual bus in its own process:

    ros2 run hop_sim emulated_driver_node --ros-args --params-file config/driver.yaml

The unchanged hop_driver node (the same topics, services and safety layer), its bus handed in by
hop_sim.emulated_bus.InProcessDrives (the joint behind each drive: config/emulated_drives.yaml).
For trying the driver without drives; the robot path with the leg behind its drives is
`launch/robot.py --emulate` (hop-emulated-drives, a process of their own).
"""

from __future__ import annotations

from hop_vmc.ros_common import run


def main(args: list[str] | None = None) -> int:
    from hop_driver.node import DriverNode
    from hop_sim.emulated_bus import InProcessDrives

    return run(lambda: DriverNode(bus=InProcessDrives()), args)
