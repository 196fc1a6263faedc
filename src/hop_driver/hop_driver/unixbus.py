"""A CAN bus between processes on one machine, over a Unix-domain socket: python-can interface
`hop_unix` (registered as an entry point), for machines without vcan. Nothing leaves the machine.

    can.Bus(interface="hop_unix", channel="/tmp/hop-can.sock", receive_own_messages=True)

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import collections
import os
import select
import selectors
import socket
import struct
import threading
import time
from typing import Any, Callable

import can

FRAME = struct.Struct("<IBB8sd")
HELLO_ECHO = b"E"   # a client's first datagram when it wants its own frames back
FILTERS = b"F"      # then (id, mask) pairs of "<II": a client's acceptance filters (none: every frame)
FILTER = struct.Struct("<II")
_EXTENDED_FLAG, _EXTENDED_GIVEN = 0x8000_0000, 0x4000_0000   # in a filter's id: the frame type it takes, if given
MAX_FILTERS = 64
_ID_MASK = 0x1FFF_FFFF   # the 29 bits of an extended identifier
#: A client's frames sent together (the master's set points and SYNC of one cycle: send_batch) go
#: to the hub as one datagram of up to this many: one wake-up of the hub's thread, not one per frame
TX_BATCH_FRAMES = 8
_DATAGRAM = max(TX_BATCH_FRAMES * FRAME.size, 1 + MAX_FILTERS * FILTER.size)   # the longest datagram a client sends
PENDING_FRAMES = 4096   # frames queued for a client that does not read; beyond: lost (counted)
#: The frames the hub puts on the bus in one round of its thread (a SYNC, the drives' answers to it,
#: the master's set points) go to each client as one datagram of up to this many frames: one
#: wake-up of its reader instead of one per frame, as a socketcan reader that wakes to a queue
BATCH_FRAMES = 16
_RX_DATAGRAM = BATCH_FRAMES * FRAME.size
#: A client's frames that the hub has not taken yet (its socket holds ~10), queued in the client as
#: a CAN controller's transmit queue holds them; beyond: lost, counted in `tx_dropped` (socketcan: ENOBUFS)
TX_QUEUE_FRAMES = 4096
#: At shutdown the client's queued frames (the driver's last zero and disable) get this long to go out
TX_FLUSH_AT_SHUTDOWN_S = 0.5
TX_FLUSH_POLL_S = 0.001   # ... tried again this often
_EXTENDED, _REMOTE, _ERROR = 0x01, 0x02, 0x04


def encode(msg: can.Message, bus_time_s: float = 0.0) -> bytes:
    flags = (_EXTENDED if msg.is_extended_id else 0) | (_REMOTE if msg.is_remote_frame else 0) | (
        _ERROR if msg.is_error_frame else 0)
    data = bytes(msg.data)
    if len(data) > 8:
        raise can.CanOperationError(f"hop_unix carries classic CAN frames (8 bytes), got {len(data)}")
    return FRAME.pack(msg.arbitration_id, flags, len(data), data.ljust(8, b"\0"), bus_time_s)


def stamped(raw: bytes, bus_time_s: float) -> bytes:
    """The frame with its time on the bus."""
    return raw[:-8] + struct.pack("<d", bus_time_s)


def decode(raw: bytes, channel: str) -> can.Message:
    arbitration_id, flags, dlc, data, bus_time_s = FRAME.unpack(raw)
    return can.Message(timestamp=bus_time_s or time.time(), arbitration_id=arbitration_id,
                       is_extended_id=bool(flags & _EXTENDED),
                       is_remote_frame=bool(flags & _REMOTE), is_error_frame=bool(flags & _ERROR), dlc=dlc,
                       data=data[:dlc], channel=channel)


def _acceptance(pairs: list[tuple[int, int]]) -> tuple[frozenset[tuple[int, bool]], tuple[tuple[int, int, bool | None],
                                                                                          ...]]:
    """A client's filters as the hub checks them for every frame: the exact ones (a full mask and
    a given frame type) as a set of (id, extended), the others as (id, mask, extended or None)."""
    exact, general = set(), []
    for fid, mask in pairs:
        can_id, ext = fid & _ID_MASK, (bool(fid & _EXTENDED_FLAG) if fid & _EXTENDED_GIVEN else None)
        full = _ID_MASK if ext else 0x7FF
        if ext is not None and mask & full == full:
            exact.add((can_id, ext))
        else:
            general.append((can_id, mask, ext))
    return frozenset(exact), tuple(general)


class Hub:
    """The bus: accepts clients on `path` and passes each frame to all others and to `listeners`
    (callables taking a can.Message, run on the hub's thread). `send` puts a frame of the hub's
    own (an emulated drive's) on the bus."""

    def __init__(self, path: str) -> None:
        self.path = path
        if os.path.exists(path):
            os.unlink(path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._server.bind(path)
        self._server.listen(8)
        self._clients: list[socket.socket] = []
        self._echo: set[socket.socket] = set()   # clients that receive their own frames
        # clients' acceptance filters: (id, mask, extended) triples; a client not here takes every frame
        self._filters: dict[socket.socket, tuple[frozenset[tuple[int, bool]], tuple[tuple[int, int, bool | None],
                                                                                    ...]]] = {}
        self._pending: dict[socket.socket, collections.deque[bytes]] = {}   # frames waiting for a slow client
        self.dropped = 0   # frames a client lost because it did not read (its queue was full)
        self.queued = 0    # times a client's socket was full and its frames waited in the hub
        self.frames = 0    # frames on the bus: every one a client sent, and the hub's own
        self._lock = threading.RLock()
        self.listeners: list[Callable[[can.Message], None]] = []
        # called on the hub's thread after every round in which all waiting frames were handed
        # on, and at least every idle_s: the drives' clock (their supervision then judges the
        # master's heartbeat only after every frame that had arrived has been read). What it
        # returns, if not None, is the next idle_s: how long it may wait for frames before it wants
        # to be called again [s]
        self.on_idle: Callable[[], float | None] | None = None
        self.idle_s = 0.001
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._server, selectors.EVENT_READ)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._selector.register(self._wake_r, selectors.EVENT_READ)
        # frames put on the bus during the hub thread's current round, per client (None: no round)
        self._round: dict[socket.socket, list[bytes]] | None = None
        self._thread_id: int | None = None
        self._running = True
        self._thread = threading.Thread(target=self._run, name="hop-can-hub", daemon=True)
        self._thread.start()

    @property
    def client_count(self) -> int:
        """Clients connected and accepted: each gets the frames sent from now on."""
        with self._lock:
            return len(self._clients)

    def send(self, msg: can.Message) -> None:
        """A frame from the hub's side (a drive in this process) to every client."""
        self.frames += 1
        self._broadcast(encode(msg, time.time()), None)

    def _broadcast(self, raw: bytes, source: socket.socket | None) -> None:
        with self._lock:
            clients = list(self._clients)
            filters = self._filters
        round_ = self._round if threading.get_ident() == self._thread_id else None
        can_id = extended = None
        for client in clients:
            if client is source and client not in self._echo:
                continue
            accept = filters.get(client)
            if accept is not None:
                if can_id is None:
                    can_id, flags = struct.unpack_from("<IB", raw)
                    extended = bool(flags & _EXTENDED)
                exact, general = accept
                if (can_id, extended) not in exact and not any(
                        (can_id & mask) == (fid & mask) and ext in (None, extended) for fid, mask, ext in general):
                    continue
            if round_ is not None:   # the hub's own round: handed on when it ends, in one datagram
                round_.setdefault(client, []).append(raw)
            else:
                self._deliver(client, [raw])

    def _deliver(self, client: socket.socket, frames: list[bytes]) -> None:
        """Frames to one client, in order: at once, up to BATCH_FRAMES in a datagram, or queued
        behind the frames that already wait for it (up to PENDING_FRAMES; beyond: lost, counted)."""
        with self._lock:
            queue = self._pending.get(client)
            if not queue:
                sent = 0
                while sent < len(frames):
                    chunk = frames[sent:sent + BATCH_FRAMES]
                    try:
                        client.send(b"".join(chunk))
                    except BlockingIOError:   # its socket is full: queue, and send when it is writable
                        self.queued += 1
                        queue = self._pending[client] = collections.deque()
                        self._watch(client, selectors.EVENT_READ | selectors.EVENT_WRITE)
                        break
                    except OSError:
                        self._drop(client)
                        return
                    sent += len(chunk)
                else:
                    return
                frames = frames[sent:]
            room = max(0, PENDING_FRAMES - len(queue))
            queue.extend(frames[:room])
            self.dropped += max(0, len(frames) - room)

    def _watch(self, client: socket.socket, events: int) -> None:
        try:
            self._selector.modify(client, events)
        except (KeyError, ValueError):
            pass
        if threading.current_thread() is not self._thread:
            try:
                self._wake_w.send(b"w")   # the hub's thread selects again with the new events
            except BlockingIOError:
                pass   # a wake-up is already waiting

    def _flush(self, client: socket.socket) -> None:
        """Send what waits for a client that can take frames again."""
        with self._lock:
            queue = self._pending.get(client)
            while queue:
                chunk = [queue[k] for k in range(min(BATCH_FRAMES, len(queue)))]
                try:
                    client.send(b"".join(chunk))
                except BlockingIOError:
                    return
                except OSError:
                    self._drop(client)
                    return
                for _ in chunk:
                    queue.popleft()
            self._pending.pop(client, None)
            self._watch(client, selectors.EVENT_READ)

    def _drop(self, client: socket.socket) -> None:
        with self._lock:
            self._echo.discard(client)
            self._filters = {k: v for k, v in self._filters.items() if k is not client}
            self._pending.pop(client, None)
            if client in self._clients:
                self._clients.remove(client)
                try:
                    self._selector.unregister(client)
                except (KeyError, ValueError):
                    pass
                client.close()

    def _run(self) -> None:
        self._thread_id = threading.get_ident()
        while self._running:
            ready = self._selector.select(timeout=self.idle_s if self.on_idle else 0.5)
            self._round = {}
            try:
                if not self._take(ready):
                    return
                if self.on_idle is not None:
                    wait_s = self.on_idle()
                    if wait_s is not None:
                        self.idle_s = wait_s
            finally:   # what the round put on the bus, to each client in one datagram (in bus order)
                round_, self._round = self._round, None
                for client, frames in round_.items():
                    if client in self._clients:
                        self._deliver(client, frames)

    def _take(self, ready: list) -> bool:
        """Read every socket select found ready; False: the hub is closing."""
        for key, events in ready:
            sock = key.fileobj
            if sock is self._wake_r:
                if not self._running:
                    return False
                try:
                    self._wake_r.recv(4096)
                except BlockingIOError:
                    pass
                continue
            if events & selectors.EVENT_WRITE:
                self._flush(sock)
                if not events & selectors.EVENT_READ:
                    continue
            if sock is self._server:
                client, _ = self._server.accept()
                client.setblocking(False)
                with self._lock:
                    self._clients.append(client)
                self._selector.register(client, selectors.EVENT_READ)
                continue
            self._drain(sock)
        return True

    def _drain(self, sock: Any) -> None:
        """Hand on every frame waiting on one client's socket, in order."""
        while True:
            try:
                raw = sock.recv(_DATAGRAM)
            except BlockingIOError:
                return
            except OSError:
                raw = b""
            if raw == HELLO_ECHO:
                self._echo.add(sock)
                continue
            if raw[:1] == FILTERS and (len(raw) - 1) % FILTER.size == 0:
                pairs = [FILTER.unpack_from(raw, 1 + k * FILTER.size) for k in range((len(raw) - 1) // FILTER.size)]
                with self._lock:
                    if pairs:
                        self._filters = {**self._filters, sock: _acceptance(pairs)}
                    else:
                        self._filters = {k: v for k, v in self._filters.items() if k is not sock}
                continue
            if not raw or len(raw) % FRAME.size:   # closed (or garbage): the client is gone
                self._drop(sock)
                return
            for k in range(0, len(raw), FRAME.size):   # one frame, or a client's batch (send_batch) in order
                self._take_frame(raw[k:k + FRAME.size], sock)

    def _take_frame(self, raw: bytes, sock: Any) -> None:
        """One frame from a client onto the bus: to the other clients and to the hub's listeners."""
        if not FRAME.unpack(raw)[4]:   # a sender that gave no time: now
            raw = stamped(raw, time.time())
        self.frames += 1
        self._broadcast(raw, sock)
        msg = decode(raw, self.path)
        for listener in self.listeners:
            listener(msg)

    def close(self) -> None:
        self._running = False
        self._wake_w.send(b"x")
        self._thread.join(timeout=2.0)
        with self._lock:
            for client in self._clients:
                client.close()
            self._clients = []
        self._server.close()
        if os.path.exists(self.path):
            os.unlink(self.path)


class UnixSocketBus(can.BusABC):
    """python-can bus `hop_unix`: a client of a Hub at `channel` (a socket path)."""

    def __init__(self, channel: str, receive_own_messages: bool = False, connect_timeout_s: float = 30.0,
                 **kwargs: Any) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        # frames the hub's socket had no room for, oldest first: sent before any newer one
        self._tx_queue: collections.deque[bytes] = collections.deque()
        self._tx_lock = threading.Lock()
        self._rx_frames: collections.deque[bytes] = collections.deque()   # the rest of the last datagram
        self.tx_dropped = 0
        self._hub_filters = False            # the hub filters for us (set_filters)
        deadline = time.monotonic() + connect_timeout_s
        while True:   # the hub's process may still be starting
            try:
                self._sock.connect(channel)
                break
            except (FileNotFoundError, ConnectionRefusedError) as err:
                if time.monotonic() > deadline:
                    self._sock.close()
                    raise can.CanInitializationError(f"no hop_unix bus at {channel}: {err}") from err
                time.sleep(0.05)
        if receive_own_messages:   # the hub echoes our frames, in bus order
            self._sock.send(HELLO_ECHO)
        self.channel_info = f"hop_unix {channel}"
        self._channel = channel
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Never waits for the hub, as a CAN controller's transmit never waits for a reader: a frame
        the hub's socket has no room for is queued here, stamped with the time it was sent, and
        goes out before any newer one (at the next send or receive)."""
        self._transmit(encode(msg, time.time()))

    def send_batch(self, msgs: list[can.Message]) -> None:
        """Frames sent together, in order, as send() sends each (one time stamp for all): one
        datagram of up to TX_BATCH_FRAMES to the hub, where send() takes one each. The driver's
        cycle sends its set points and SYNC so (hop_driver.master.ElmoMaster.cycle)."""
        now = time.time()
        for k in range(0, len(msgs), TX_BATCH_FRAMES):
            self._transmit(b"".join(encode(m, now) for m in msgs[k:k + TX_BATCH_FRAMES]))

    def _transmit(self, raw: bytes) -> None:
        with self._tx_lock:
            if self._tx_queue or not self._send_now(raw):
                if len(self._tx_queue) >= TX_QUEUE_FRAMES:
                    self.tx_dropped += 1
                else:
                    self._tx_queue.append(raw)
                self._flush_locked()

    def _send_now(self, raw: bytes) -> bool:
        try:
            self._sock.send(raw, socket.MSG_DONTWAIT)
        except BlockingIOError:
            return False
        except OSError as err:
            raise can.CanOperationError(f"hop_unix send failed: {err}") from err
        return True

    def _flush_locked(self) -> None:
        queue = self._tx_queue
        while queue and self._send_now(queue[0]):
            queue.popleft()

    @property
    def tx_queued(self) -> int:
        """Frames waiting for room in the hub's socket."""
        return len(self._tx_queue)

    def _apply_filters(self, filters: Any) -> None:
        """python-can's set_filters: to the hub, which filters for us (none: every frame)."""
        if filters and len(filters) > MAX_FILTERS:
            raise can.CanOperationError(f"hop_unix takes at most {MAX_FILTERS} filters, got {len(filters)}")
        pairs = b"".join(FILTER.pack((f["can_id"] & _ID_MASK) | (_EXTENDED_FLAG if f.get("extended") else 0)
                                     | (_EXTENDED_GIVEN if "extended" in f else 0), f["can_mask"] & _ID_MASK)
                         for f in (filters or []))
        try:
            self._transmit(FILTERS + pairs)   # in order with the frames before it
        except can.CanOperationError as err:
            raise can.CanOperationError(f"hop_unix filters not set: {err}") from err
        self._hub_filters = bool(filters)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._tx_queue:   # the hub reads again: what waits goes out
            with self._tx_lock:
                self._flush_locked()
        if self._rx_frames:   # the rest of a datagram of several
            return decode(self._rx_frames.popleft(), self._channel), self._hub_filters
        # the frame if one is there, else wait for it in select (a timeout to the microsecond: the
        # driver's cycle waits here to its next grid point; a socket's own timeout is in whole ms)
        try:
            raw = self._sock.recv(_RX_DATAGRAM, socket.MSG_DONTWAIT)
        except BlockingIOError:
            if timeout is not None and timeout <= 0.0:
                return None, False
            try:
                ready, _, _ = select.select([self._sock], [], [], timeout)
                if not ready:
                    return None, False
                raw = self._sock.recv(_RX_DATAGRAM, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return None, False
            except (OSError, ValueError) as err:
                raise can.CanOperationError(f"hop_unix receive failed: {err}") from err
        except OSError as err:
            raise can.CanOperationError(f"hop_unix receive failed: {err}") from err
        size = len(raw)
        if not size or size % FRAME.size:
            raise can.CanOperationError("hop_unix bus closed")
        if size > FRAME.size:
            self._rx_frames.extend(raw[k:k + FRAME.size] for k in range(FRAME.size, size, FRAME.size))
            raw = raw[:FRAME.size]
        return decode(raw, self._channel), self._hub_filters

    def shutdown(self) -> None:
        deadline = time.monotonic() + TX_FLUSH_AT_SHUTDOWN_S
        while self._tx_queue and time.monotonic() < deadline:
            with self._tx_lock:
                self._flush_locked()
            if self._tx_queue:
                time.sleep(TX_FLUSH_POLL_S)
        super().shutdown()
        self._sock.close()
