"""hop-commission-emulated: hop-commission against the emulated drives on a hop_unix bus of its
own (their own clock, a joint each behind them), the operator's hands played by EmulatedHands, one
mistake in the robot's setup injected on request (MISTAKES): the whole tool, non-interactive.

    hop-commission-emulated [--mistake NAME] [--out DIR]
"""

from __future__ import annotations

import argparse
import struct
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

from hop_driver.commission import Commissioner, Result, settings_from, write_outputs
from hop_driver.master import DriverConfig
from hop_driver.protocol import Mode, Obj
from hop_driver.unixbus import Hub
from hop_sim.drives_process import TICK_S, DrivesClock
from hop_sim.emulated_bus import drive_motors, emulator_defaults
from hop_sim.emulator import EmulatedDrive, MotorModel, emulated_drives
from hop_vmc.config import config_path, load_parameters

DRIVER_NODE = "hop_driver"   # the section of driver.yaml the tool reads, as the driver does

#: what is wrong on the robot: (node IDs on the bus in joint order, motors) -> the same, changed;
#: then a change of the drives themselves
Setup = Callable[[list[int], list[MotorModel]], tuple[list[int], list[MotorModel]]]


MISTAKES: dict[str, Setup] = {
    "none": lambda ids, motors: (ids, motors),
    "swapped_node_ids": lambda ids, motors: (ids[::-1], motors),
    "flipped_polarity": lambda ids, motors: (ids, [replace(motors[0], polarity=-motors[0].polarity), motors[1]]),
    "encoder_counts_x4": lambda ids, motors: (ids, [replace(m, encoder_counts_per_rev=4 * m.encoder_counts_per_rev)
                                                    for m in motors]),
    "zero_offset": lambda ids, motors: (ids, [replace(motors[0], zero_offset_rad=motors[0].zero_offset_rad + 0.3),
                                              motors[1]]),
    "rated_current": lambda ids, motors: (ids, [motors[0], replace(motors[1],
                                                                   rated_current_a=0.8 * motors[1].rated_current_a)]),
    "max_torque_low": lambda ids, motors: (ids, [replace(motors[0], max_torque_permille=1500.0), motors[1]]),
    "no_cst": lambda ids, motors: (ids, motors),         # the drive's 0x6502: see _drive_changes
    "refused_1016": lambda ids, motors: (ids, motors),   # the drive refuses 0x1016 writes
}


def _drive_changes(mistake: str, drives: list[EmulatedDrive]) -> None:
    if mistake == "no_cst":   # profile torque only
        drives[1].od[(Obj.SUPPORTED_MODES, 0)] = struct.pack("<I", 1 << (Mode.PROFILE_TORQUE - 1))
    elif mistake == "refused_1016":
        drives[0].refused_writes.add(Obj.CONSUMER_HEARTBEAT)


@dataclass
class Stand:
    """The emulated drives on a hop_unix bus; `config` reaches them."""

    hub: Hub
    drives: list[EmulatedDrive]
    config: DriverConfig

    def close(self) -> None:
        self.hub.close()


def stand(config: DriverConfig, mistake: str, socket_path: str) -> Stand:
    if mistake not in MISTAKES:
        raise ValueError(f"no mistake {mistake!r}; one of {sorted(MISTAKES)}")
    ids, motors = MISTAKES[mistake](list(config.node_ids), drive_motors(config, emulator_defaults()))
    hub = Hub(socket_path)
    drives = emulated_drives(ids, motors, send=hub.send, clock="bus")
    _drive_changes(mistake, drives)
    hub.listeners = [d.on_message_received for d in drives]
    hub.idle_s, hub.on_idle = TICK_S, DrivesClock(drives, None, "bus", 0.0).tick
    return Stand(hub, drives, replace(config, interface="hop_unix", channel=socket_path))


class EmulatedHands:
    """The operator's hands on the emulated joints: turned as asked, the leg held at the pose."""

    def __init__(self, drives: Sequence[EmulatedDrive]) -> None:
        self.drives = list(drives)

    def _drive(self, joint: int) -> EmulatedDrive:
        return next(d for d in self.drives if d.joint == joint)

    def move(self, joint: int, name: str, angle_rad: float, readout: Callable[[], str]) -> None:
        d = self._drive(joint)
        d.turn_by_hand(d.q + angle_rad)

    def hold(self, pose_rad: Sequence[float], readout: Callable[[], str]) -> None:
        for j, q in enumerate(pose_rad):
            self._drive(j).turn_by_hand(q)

    def in_the_air(self) -> None:
        pass


def commission(mistake: str = "none", params: str | None = None, log: Callable[[str], None] = print,
               enabled_steps: bool = True) -> Result:
    """hop-commission against the emulated drives with `mistake`: its result."""
    values = load_parameters(params or f"{config_path('robot.yaml')},{config_path('driver.yaml')}", DRIVER_NODE)
    config, safety, settings = settings_from(values)
    with tempfile.TemporaryDirectory(prefix="hop-commission-") as tmp:
        bench = stand(config, mistake, str(Path(tmp) / "can.sock"))
        try:
            # the drives' joints start at the reference pose, as the operator left the leg
            for d in bench.drives:
                d.turn_by_hand(settings.reference_pose_rad[d.joint])
            return Commissioner(bench.config, safety, settings, EmulatedHands(bench.drives), log=log).run(enabled_steps)
        finally:
            bench.close()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-commission-emulated", description=__doc__.splitlines()[0])
    ap.add_argument("--mistake", default="none", choices=sorted(MISTAKES))
    ap.add_argument("--out", default="build/commission/emulated")
    ap.add_argument("--params", help="robot.yaml,driver.yaml (default: the project's)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    result = commission(args.mistake, args.params)
    for p in write_outputs(Path(args.out), result, f"hop-commission-emulated --mistake {args.mistake}"):
        print(f"wrote {p}")
    return 1 if result.failed else 0


if __name__ == "__main__":
    sys.exit(main())
