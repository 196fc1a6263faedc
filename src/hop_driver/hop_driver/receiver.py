"""The CAN receive thread of the master: the cyclic frames to their handlers by one dict lookup.

python-can's Notifier hands every frame to each of canopen's listeners (its MessageListener,
which looks the id up among the Network's subscriptions, and its NodeScanner): about 40 µs of
CPU per frame here, seven frames per 2 ms cycle (the SYNC's echo, the RPDOs' echoes, four TPDOs).
This thread takes the frames from the bus itself: a SYNC echo or TPDO goes straight to its
handler, the echoes of our own set points (nobody reads them) are dropped, and every other frame
(SDO answers, EMCY, heartbeats, NMT) goes to canopen's `Network.notify` as its MessageListener
would pass it on. As with the Notifier, a handler's exception is logged and counted and the thread
goes on (logged at its 1st, 10th, 100th ... time); a failing bus ends it (`exception`), and the
master's receive-lag watchdog sees that.
"""

from __future__ import annotations

import logging
import threading
from typing import Callable, Iterable

import can

Handler = Callable[[int, bytearray, float], None]

#: Longest wait in one bus.recv(): how long stop() may take (canopen's Notifier waits 1 s)
RECV_TIMEOUT_S = 0.1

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
        self.handler_errors = 0
        self.exception: BaseException | None = None
        #: can id -> handler, read by the thread for each frame (a test may wrap one)
        self.fast = dict(fast)
        self._notify, self._drop = notify, frozenset(drop)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0 * RECV_TIMEOUT_S + 1.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def _run(self) -> None:
        fast, drop, notify, recv = self.fast, self._drop, self._notify, self.bus.recv
        while not self._stop.is_set():
            try:
                msg = recv(RECV_TIMEOUT_S)
            except (can.CanError, OSError, ValueError) as err:
                if not self._stop.is_set():
                    self.exception = err
                    log.error("CAN receive stopped: %s", err)
                return
            if msg is None or msg.is_error_frame or msg.is_remote_frame:
                continue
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
