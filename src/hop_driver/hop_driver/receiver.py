"""The CAN receive thread of the master: the cyclic frames to their handlers by one dict lookup,
and the driver's cycle between them (hop_driver.grid: no wait for a frame past the next grid point).

python-can's Notifier hands every frame to each of canopen's listeners: about 40 µs of CPU per
frame here, seven frames per 2 ms cycle. This thread takes the frames from the bus itself: a SYNC
echo or TPDO goes straight to its handler, the echoes of our own set points (nobody reads them) are
dropped, and every other frame (SDO answers, EMCY, heartbeats, NMT) goes to canopen's
`Network.notify` as its MessageListener would pass it on. As with the Notifier, a handler's
exception is logged and counted and the thread goes on (logged at its 1st, 10th, 100th ... time);
a failing bus ends it (`exception`) and the cycle with it (the Tick's `on_error`).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable, Iterable

import can

from hop_driver.grid import Tick

Handler = Callable[[int, bytearray, float], None]

#: Longest wait in one bus.recv(): how long stop() may take (canopen's Notifier waits 1 s)
RECV_TIMEOUT_S = 0.1
#: Frames taken while a step is due before it runs all the same (a bus that never falls quiet)
FRAMES_BEFORE_STEP = 32

log = logging.getLogger(__name__)


def _decade(count: int) -> bool:
    """1, 10, 100, ...: when a repeated error is logged again."""
    while count and count % 10 == 0:
        count //= 10
    return count == 1


class Receiver:
    def __init__(self, bus: can.BusABC, notify: Handler, fast: dict[int, Handler], drop: Iterable[int] = (),
                 name: str = "hop-can-rx") -> None:
        self.bus = bus
        #: the cycle this thread steps between frames (set_tick), or None
        self.tick: Tick | None = None
        self.handler_errors = 0
        self.exception: BaseException | None = None
        #: can id -> handler, read by the thread for each frame (a test may wrap one)
        self.fast = dict(fast)
        self._notify, self._drop = notify, frozenset(drop)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def set_tick(self, tick: Tick | None) -> None:
        """Step `tick` on this thread from now on (None: no more; a step in progress is waited for)."""
        old, self.tick = self.tick, tick
        if old is not None and old is not tick:
            old.stop()

    def stop(self, timeout_s: float = 2.0 * RECV_TIMEOUT_S + 1.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def _run(self) -> None:
        fast, drop, notify, recv, clock = self.fast, self._drop, self._notify, self.bus.recv, time.monotonic
        drained, taken = True, 0   # the bus had nothing waiting at the last look; frames since the last step
        while not self._stop.is_set():
            tick = self.tick
            wait_s = RECV_TIMEOUT_S
            if tick is not None and tick.running:
                wait_s = tick.wait_s(clock())
                # a due step waits for the frames already there (its decision on the newest
                # sample; a late step does not leave a backlog behind), up to FRAMES_BEFORE_STEP
                if wait_s <= 0.0 and (drained or taken >= FRAMES_BEFORE_STEP):
                    tick.run_due(clock())
                    drained, taken = False, 0   # what the step's frames brought, before the next one
                    wait_s = tick.wait_s(clock())
                wait_s = min(wait_s, RECV_TIMEOUT_S)
            try:
                msg = recv(wait_s)
            except (can.CanError, OSError, ValueError) as err:
                if not self._stop.is_set():
                    self.exception = err
                    log.error("CAN receive stopped: %s", err)
                    if tick is not None:   # and the cycle with it: said to its owner
                        tick.fail(err)
                return
            drained = msg is None
            if msg is None or msg.is_error_frame or msg.is_remote_frame:
                continue
            taken += 1
            can_id = msg.arbitration_id
            try:
                handler = fast.get(can_id)
                if handler is not None:
                    handler(can_id, msg.data, msg.timestamp)
                elif can_id not in drop:
                    notify(can_id, msg.data, msg.timestamp)
            except Exception as err:  # noqa: BLE001 - as canopen's listener: one frame's error ends nothing
                self.handler_errors += 1
                if _decade(self.handler_errors):   # the 1st, 10th, 100th ...: no log line per 2 ms frame
                    log.error("CAN frame 0x%03X: %r (%d such errors)", can_id, err, self.handler_errors)
