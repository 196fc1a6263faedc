"""hop-emulated-drives: the two emulated drives in a process of their own, on a `hop_unix` bus.

    hop-emulated-drives --socket /tmp/hop-can.sock [--params config/driver.yaml]

As real drives are: the driver's process (can.interface hop_unix, can.channel the socket, emulate
false) does only the master's work, and the drives keep their own clock. They produce their
heartbeat by time and consume the master's (0x1016, set by the driver at configure); when the
master's heartbeat stops (the driver hangs or is killed) they raise EMCY 0x8130 and react as
0x6007 says (fault: motors off). Events go to stdout, a line each. SIGINT or SIGTERM ends it.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from dataclasses import replace
from typing import Sequence

from hop_driver.emulator import EmulatedDrive
from hop_driver.master import DriverConfig
from hop_driver.unixbus import Hub
from hop_vmc.config import config_path, load_parameters

TICK_S = 0.001   # the drives' clock


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hop-emulated-drives", description=__doc__.splitlines()[0])
    ap.add_argument("--socket", required=True, help="path of the hop_unix bus socket (created here)")
    ap.add_argument("--params", default=str(config_path("driver.yaml")), help="driver.yaml (node IDs, motor model)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    config = DriverConfig.from_parameters(load_parameters(args.params, "hop_driver"))
    hub = Hub(args.socket)
    drives = []
    for node_id, start, pol, off in zip(config.node_ids, config.emulator_initial_rad, config.polarity,
                                        config.zero_offsets_rad):
        motor = replace(config.emulator, polarity=pol, zero_offset_rad=off, initial_position_rad=start)
        drives.append(EmulatedDrive(node_id, "", motor, send=hub.send))
    states = [d.state for d in drives]

    def tick() -> None:   # on the hub's thread, after every frame that had arrived was handed on
        now = time.monotonic()
        for i, d in enumerate(drives):
            d.tick(now)
            while d.events:
                print(f"hop-emulated-drives: {d.events.pop(0)}", flush=True)
            if d.state is not states[i]:
                states[i] = d.state
                print(f"hop-emulated-drives: drive {d.node_id}: {d.state.value}", flush=True)

    hub.listeners = [d.on_message_received for d in drives]
    hub.idle_s, hub.on_idle = TICK_S, tick
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"hop-emulated-drives: drives {list(config.node_ids)} on hop_unix {args.socket}", flush=True)
    try:
        stop.wait()
    finally:
        hub.close()
    print("hop-emulated-drives: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
