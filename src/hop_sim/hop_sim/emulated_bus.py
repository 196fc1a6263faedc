"""The emulated drives on the driver's own bus, in its process: a stand-in for the robot's CAN bus.

`InProcessDrives` is a bus factory for the driver (`DriverNode(bus=...)`, `ElmoMaster(bus=...)`):
it opens a python-can virtual bus, puts two emulated drives (hop_sim.emulator) on it, and hands the
master a `PolledBus`, on which every frame sent is answered by the drives before the call returns,
as a real drive answers within microseconds. The drives' encoders read as the robot's do: with its
polarity and zero offsets (config/driver.yaml); the joint behind each drive is `emulator.*` of
config/emulated_drives.yaml.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, fields, replace
from typing import Any, Callable, Mapping, Sequence

import can

from hop_driver.master import DriverConfig
from hop_sim.emulator import EmulatedDrive, MotorModel, emulated_drives
from hop_vmc.config import config_path, load_parameters

#: the emulated drives' own parameters (the joint behind each drive, its start angle)
EMULATOR_FILE = "emulated_drives.yaml"
EMULATOR_NODE = "hop_emulated_drives"


@dataclass(frozen=True)
class EmulatorConfig:
    """What is behind each emulated drive without a leg: `motor`, MotorModel fields (emulator.*),
    and the joints' start angles (emulator_initial_rad)."""

    motor: Mapping[str, float]
    initial_rad: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self) -> None:
        names = {f.name for f in fields(MotorModel)}
        unknown = sorted(set(self.motor) - names)
        if unknown:
            raise ValueError(f"EmulatorConfig.motor: no MotorModel field {unknown}")

    @classmethod
    def from_parameters(cls, v: Mapping[str, Any]) -> EmulatorConfig:
        return cls(motor={k.removeprefix("emulator."): float(val) for k, val in v.items() if k.startswith("emulator.")},
                   initial_rad=tuple(float(x) for x in v["emulator_initial_rad"]))


def emulator_defaults(path: str | None = None) -> EmulatorConfig:
    """config/emulated_drives.yaml (or `path`)."""
    return EmulatorConfig.from_parameters(load_parameters(path or config_path(EMULATOR_FILE), EMULATOR_NODE))


def drive_motors(config: DriverConfig, emulator: EmulatorConfig) -> list[MotorModel]:
    """Each drive's MotorModel: the actuator and encoder as the driver has them, emulator.* for the
    rest, the joint's polarity, zero offset and start angle."""
    if len(emulator.initial_rad) != len(config.node_ids):
        raise ValueError(f"emulator_initial_rad needs {len(config.node_ids)} entries, got {emulator.initial_rad}")
    base = replace(MotorModel(**emulator.motor), gear_ratio=config.gear_ratio,
                   torque_constant_nm_per_a=config.torque_constant_nm_per_a, rated_current_a=config.rated_current_a,
                   max_current_a=config.max_current_a, encoder_counts_per_rev=config.encoder_counts_per_rev)
    return [replace(base, polarity=pol, zero_offset_rad=off, initial_position_rad=start)
            for pol, off, start in zip(config.polarity, config.zero_offsets_rad, emulator.initial_rad)]


class PolledBus(can.BusABC):
    """The master's bus with in-process devices on it: after each frame sent, every device takes
    and answers what is waiting for it (`poll()`), so that its answers are on the bus before the
    master's next frame, as a real drive's are. Shutting it down closes the devices too."""

    def __init__(self, inner: can.BusABC, devices: Sequence[Any]) -> None:
        self._inner = inner
        self.devices = list(devices)
        self._lock = threading.Lock()
        super().__init__(channel=getattr(inner, "channel_info", "polled"))
        self.channel_info = f"polled {getattr(inner, 'channel_info', '')}"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        with self._lock:
            self._inner.send(msg, timeout)
            for device in self.devices:
                device.poll()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), False

    def shutdown(self) -> None:
        self._inner.shutdown()
        for device in self.devices:
            device.close()
        super().shutdown()


class InProcessDrives:
    """A bus factory for the driver: each call opens a virtual bus on the driver's `can.channel`
    with two emulated drives on it. `drives` are those of the last bus opened; `prepare`, if set,
    gets them before the master does (a test's drives as an earlier run left them)."""

    def __init__(self, emulator: EmulatorConfig | None = None) -> None:
        self.emulator = emulator if emulator is not None else emulator_defaults()
        self.drives: list[EmulatedDrive] = []
        self.prepare: Callable[[list[EmulatedDrive]], None] | None = None

    def __call__(self, config: DriverConfig) -> PolledBus:
        self.drives = emulated_drives(config.node_ids, drive_motors(config, self.emulator), channel=config.channel)
        if self.prepare is not None:
            self.prepare(self.drives)
        inner = can.Bus(interface="virtual", channel=config.channel, receive_own_messages=True)
        return PolledBus(inner, self.drives)
