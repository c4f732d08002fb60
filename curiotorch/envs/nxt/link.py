"""The resource manager: an LCP link to a brick over any pyserial URL (paper §2.1 "resource manager").

``Link(url)`` opens ``/dev/rfcomm0``, ``COM5``, ``/dev/tty.NXT-DevB-1``, ``socket://host:port`` (anything
``serial.serial_for_url`` accepts) and carries framed telegrams:

- :meth:`Link.send` for no-reply commands (no round trip), :meth:`Link.request` for a command and its reply
  (one round trip), decoded strictly by :mod:`lcp`.
- Reads accumulate until the 2-byte length and then the whole telegram are in, so short reads never
  mis-frame; each request has its own time-out; stale input is discarded before every request and after
  any error, and a reply for the wrong opcode or port is rejected, so a late reply is never taken for a
  fresh one.
- A failed request (time-out or protocol error) is retried ``retries`` times; ``max_failures``
  consecutive failed requests, or an OS-level error (link closed, EIO), take the link **down**, and
  :meth:`reconnect_if_due` reopens the port with exponential back-off (``backoff_s`` … ``backoff_max_s``)
  and checks the brick with a KEEPALIVE (retried like a request: one lost reply is not a missing brick).
  The first attempt after a drop is immediate; a link that drops again before ``stable_requests`` requests
  succeeded continues its back-off instead of restarting it, so a flapping link cannot cause a reconnect
  storm. ``on_reconnect`` callbacks run after a successful reconnect (the device manager resumes there).
- **Resynchronisation**: when the port fails *during* a call (a closed connection, EIO) and the back-off
  allows an attempt now, the call reconnects at once, replays the no-reply telegrams sent since the last
  reply arrived (the byte stream is ordered, so a reply proves everything before it was delivered; at
  most ``replay_limit`` of them) and then carries on: a dropped connection that comes straight back costs
  one reconnect and one exchange, not the caller's whole sequence of commands, and no command is lost
  unnoticed. Only when that is not possible does the call raise :class:`LinkDown` (every call then
  raises it at once until :meth:`reconnect_if_due` succeeds; its caller redoes its work, so nothing is
  replayed there).
- Errors: :class:`LinkError` (a ``ConnectionError``) is the base; :class:`BrickNotFound` when
  :meth:`Link.open` finds no port or no brick answering (one line naming the port), :class:`LinkDown`
  while the link is down, :class:`MotorsNotStopped` when the env's close could not confirm the stop.
- A write that does not complete within ``write_timeout_s`` (1 s) is a port failure.
- A no-reply KEEPALIVE is slipped in every ``keepalive_s`` so the brick does not switch itself off.

``stats`` counts round trips, no-reply sends, time-outs, protocol errors, retries, drops, reconnects
(those within a call among them: ``resyncs``) and replayed telegrams.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, fields

import serial

from curiotorch.envs.nxt import lcp

log = logging.getLogger(__name__)

try:  # tcflush/tcsetattr on a vanished tty raise termios.error, which is not an OSError
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (serial.SerialException, OSError, termios.error)
except ImportError:  # Windows
    PORT_ERRORS = (serial.SerialException, OSError)


class LinkError(ConnectionError):
    """Base class of the link's own errors (catch it to report any of them in one line)."""


class BrickNotFound(LinkError):
    """:meth:`Link.open`: the port does not exist, cannot be opened, or no brick answers on it."""


class LinkDown(LinkError):
    """The link to the brick is down; the command was not delivered."""


class MotorsNotStopped(LinkError):
    """Closing the NXT env: the brick did not confirm, within the env's ``stop_timeout_s``, that every motor
    stopped; they may still be running."""


class LinkTimeout(lcp.LCPError):
    """No complete reply within the request's time-out."""


@dataclass
class LinkStats:
    round_trips: int = 0
    sent: int = 0
    timeouts: int = 0
    protocol_errors: int = 0
    retries: int = 0
    drops: int = 0
    reconnects: int = 0
    resyncs: int = 0
    replayed: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Link:
    """A framed LCP link with time-outs, retries, keep-alive and reconnect (see the module docstring)."""

    def __init__(
        self,
        url: str,
        timeout_s: float = 0.5,
        retries: int = 1,
        max_failures: int = 2,
        backoff_s: float = 0.1,
        backoff_max_s: float = 5.0,
        keepalive_s: float = 60.0,
        settle_s: float = 0.02,
        stable_requests: int = 3,
        replay_limit: int = 32,
        write_timeout_s: float = 1.0,
        baudrate: int = 115200,
        serial_factory: Callable[..., serial.SerialBase] | None = None,
    ) -> None:
        self.url = url
        self.timeout_s = timeout_s
        self.retries = retries
        self.max_failures = max_failures
        self.backoff_s = backoff_s
        self.backoff_max_s = backoff_max_s
        self.keepalive_s = keepalive_s
        self.settle_s = settle_s
        self.stable_requests = stable_requests
        self._ok_since_up = stable_requests
        self.replay_limit = replay_limit
        # pyserial raises "Write timeout" when its deadline passed by the end of a write, even one that went
        # through: a deadline as short as a reply's time-out made a descheduled process drop its link
        self.write_timeout_s = max(write_timeout_s, timeout_s)
        self._unconfirmed: list[bytes] = []  # no-reply telegrams written since the last reply arrived
        self._replay_complete = True  # False once more than replay_limit of them were written
        self.baudrate = baudrate
        self.serial_factory = serial_factory or serial.serial_for_url
        self.stats = LinkStats()
        self.on_reconnect: list[Callable[[], None]] = []
        self.ser: serial.SerialBase | None = None
        self.up = False
        self._failures = 0
        self._backoff = backoff_s
        self._next_attempt = 0.0
        self._last_keepalive = 0.0
        self._deframer = lcp.Deframer()

    # ---- opening and closing
    def _open_port(self) -> None:
        self.ser = self.serial_factory(self.url, baudrate=self.baudrate, timeout=min(0.05, self.timeout_s),
                                       write_timeout=self.write_timeout_s)
        sock = getattr(self.ser, "_socket", None)  # socket://: send each small telegram at once (no Nagle)
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def open(self) -> Link:
        """Open the port and check that a brick answers; :class:`BrickNotFound` (one line) otherwise."""
        try:
            self._open_port()
            self._check_brick()
        except (*PORT_ERRORS, lcp.LCPError) as e:
            self._close_port()
            why = " ".join(str(e).split()) or type(e).__name__
            raise BrickNotFound(f"no NXT brick answering on {self.url!r}: {why} (is the brick on, paired "
                                f"and bound to this port? without a brick use env=nxt_twin or the "
                                f"emulator: python -m curiotorch.envs.nxt.emulator)") from e
        self.up = True
        self._failures = 0
        self._forget_unconfirmed()
        return self

    def _check_brick(self) -> None:
        """A KEEPALIVE with reply, retried ``retries`` times on a time-out or garbled reply (a port error
        is raised at once)."""
        self._last_keepalive = time.monotonic()
        for attempt in range(self.retries + 1):
            try:
                self._exchange(lcp.keep_alive(reply=True), lcp.KEEPALIVE, None)
                return
            except lcp.StatusError:
                return  # it answered: a brick is there
            except (LinkTimeout, lcp.ProtocolError):
                if attempt == self.retries:
                    raise
                time.sleep(self.settle_s)

    def _close_port(self) -> None:
        if self.ser is not None:
            sock = getattr(self.ser, "_socket", None)
            with contextlib.suppress(*PORT_ERRORS):
                if sock is not None:  # socket://: pyserial's close() sleeps 0.3 s; close the socket directly
                    with contextlib.suppress(OSError):
                        sock.shutdown(socket.SHUT_RDWR)
                    sock.close()
                    self.ser._socket = None
                    self.ser.is_open = False
                else:
                    self.ser.close()
        self.ser = None

    def close(self) -> None:
        self._close_port()
        self.up = False
        self._forget_unconfirmed()

    def __enter__(self) -> Link:
        return self if self.up else self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- state
    def _go_down(self, why: str, level: int = logging.WARNING) -> None:
        if self.up:
            log.log(level, "NXT link %s down: %s", self.url, why)
            self.stats.drops += 1
        self.up = False
        self._close_port()
        if self._ok_since_up >= self.stable_requests:  # it had been working: try again at once
            self._backoff = self.backoff_s
            self._next_attempt = time.monotonic()
        else:  # dropped again right after a reconnect: keep backing off (no storm)
            self._next_attempt = time.monotonic() + self._backoff
            self._backoff = min(self._backoff * 2, self.backoff_max_s)

    def seconds_until_retry(self) -> float:
        return 0.0 if self.up else max(0.0, self._next_attempt - time.monotonic())

    def reconnect_if_due(self) -> bool:
        """Try to reopen a down link if its back-off has elapsed; True when the link is up.

        The caller redoes what it was doing when the link went down, so nothing is replayed here."""
        if self.up:
            return True
        if time.monotonic() < self._next_attempt:
            return False
        self._forget_unconfirmed()
        return self._reconnect()

    def _reconnect(self, level: int = logging.WARNING) -> bool:
        try:
            self._close_port()
            self._open_port()
            self._reset_input()
            self._check_brick()
        except (*PORT_ERRORS, lcp.LCPError) as e:
            self._close_port()
            self._next_attempt = time.monotonic() + self._backoff
            log.info("NXT reconnect to %s failed (%s); next try in %.2f s", self.url, e, self._backoff)
            self._backoff = min(self._backoff * 2, self.backoff_max_s)
            return False
        self.up = True
        self._failures = 0
        self._ok_since_up = 0
        self.stats.reconnects += 1
        log.log(level, "NXT link %s up again", self.url)
        for callback in self.on_reconnect:
            callback()
        return self.up

    def _resync(self, why: str) -> bool:
        """The port failed during a call: go down; if the back-off allows an attempt now, reconnect and
        replay the unconfirmed no-reply telegrams. True when the call may carry on."""
        self._go_down(why, logging.INFO)  # said at warning level only if the link stays down
        if not self._replay_complete or time.monotonic() < self._next_attempt:
            log.warning("NXT link %s down: %s", self.url, why)
            return False
        replay = list(self._unconfirmed)
        if not self._reconnect(logging.INFO):
            log.warning("NXT link %s down: %s (reconnect failed)", self.url, why)
            return False
        self.stats.resyncs += 1
        try:
            for telegram in replay:  # unconfirmed again until the next reply
                self._write(telegram)
                self._note_sent(telegram)
                self.stats.replayed += 1
        except PORT_ERRORS as e:
            self._go_down(f"while replaying after a reconnect: {e}")
            return False
        return True

    def _forget_unconfirmed(self) -> None:
        self._unconfirmed.clear()
        self._replay_complete = True

    def _note_sent(self, telegram: bytes) -> None:
        if len(self._unconfirmed) >= self.replay_limit:
            self._replay_complete = False  # too many to replay: a drop before the next reply is LinkDown
        else:
            self._unconfirmed.append(telegram)

    # ---- traffic
    def _maybe_keepalive(self) -> None:
        now = time.monotonic()
        if now - self._last_keepalive >= self.keepalive_s:
            self._last_keepalive = now
            self._write(lcp.keep_alive(reply=False))
            self.stats.sent += 1

    def _write(self, telegram: bytes) -> None:
        assert self.ser is not None
        self.ser.write(lcp.frame(telegram))

    def _reset_input(self) -> None:
        assert self.ser is not None
        self.ser.reset_input_buffer()
        self._deframer.clear()

    def _read_telegram(self, deadline: float) -> bytes:
        assert self.ser is not None
        while True:
            need = self._deframer.needed()
            chunk = self.ser.read(need)
            if chunk:
                telegrams = self._deframer.feed(chunk)
                if telegrams:
                    if len(telegrams) > 1 or self._deframer.buffer:
                        raise lcp.ProtocolError("more bytes than one reply")
                    return telegrams[0]
            elif time.monotonic() >= deadline:
                raise LinkTimeout(f"no complete reply within {self.timeout_s:.3f} s "
                                  f"({len(self._deframer.buffer)} bytes buffered)")

    def _exchange(self, telegram: bytes, opcode: int, port: int | None) -> lcp.Reply:
        self._reset_input()
        self._write(telegram)
        self.stats.round_trips += 1
        raw = self._read_telegram(time.monotonic() + self.timeout_s)
        try:
            reply = lcp.decode_reply(raw, opcode)
        except lcp.StatusError:
            self._forget_unconfirmed()  # the brick's answer to this request: all before it was delivered
            raise
        if port is not None and "port" in reply.fields and reply.fields["port"] != port:
            raise lcp.ProtocolError(f"reply for port {reply.fields['port']} while waiting for port {port}")
        self._forget_unconfirmed()
        return reply

    def send(self, telegram: bytes) -> None:
        """Send a no-reply command (no round trip). A port failure is resynchronised (module docstring);
        raises :class:`LinkDown` if the link is down or cannot be brought back at once."""
        if telegram[0] & lcp.NO_REPLY_BIT == 0:
            raise ValueError("send() is for no-reply telegrams; use request()")
        if not self.up:
            raise LinkDown(self.url)
        for attempt in range(2):
            try:
                self._maybe_keepalive()
                self._write(telegram)
                self.stats.sent += 1
                self._note_sent(telegram)
                return
            except PORT_ERRORS as e:
                if attempt or not self._resync(str(e)):
                    if self.up:
                        self._go_down(str(e))
                    raise LinkDown(self.url) from e

    def request(self, telegram: bytes) -> lcp.Reply:
        """Send a command and return its decoded reply (one round trip, more on retries).

        A :class:`lcp.StatusError` (the brick answered with an error status) is raised as is and counts as a
        successful exchange. Time-outs and protocol errors are retried; when retries run out the error is
        raised, and after ``max_failures`` consecutive failures the link goes down (:class:`LinkDown`).
        A port failure (a closed connection) is resynchronised and the request sent again (module
        docstring); :class:`LinkDown` when that is not possible now.
        """
        if telegram[0] & lcp.NO_REPLY_BIT:
            raise ValueError("request() needs a reply-wanted telegram; use send()")
        if not self.up:
            raise LinkDown(self.url)
        opcode = telegram[1]
        port = telegram[2] if opcode in (lcp.GETOUTPUTSTATE, lcp.GETINPUTVALUES) else None
        error: Exception | None = None
        attempt = resyncs = 0
        while attempt <= self.retries:
            if attempt or resyncs:
                self.stats.retries += 1
            try:
                self._maybe_keepalive()
                reply = self._exchange(telegram, opcode, port)
            except lcp.StatusError:
                self._failures = 0
                raise
            except LinkTimeout as e:
                self.stats.timeouts += 1
                error = e
            except lcp.ProtocolError as e:
                self.stats.protocol_errors += 1
                error = e
                time.sleep(self.settle_s)  # let the rest of a garbled reply arrive, then discard it
            except PORT_ERRORS as e:
                # a closed connection: reconnect and replay now if the back-off allows (the next attempt
                # after a reconnect does not use up a retry: it is bounded by the back-off rule, which
                # allows no second immediate reconnect before stable_requests requests succeeded)
                if resyncs <= self.retries and self._resync(str(e)):
                    resyncs += 1
                    continue
                if self.up:
                    self._go_down(str(e))
                raise LinkDown(self.url) from e
            else:
                self._failures = 0
                self._ok_since_up += 1
                return reply
            attempt += 1
        self._failures += 1
        if self._failures >= self.max_failures:
            self._go_down(f"{self._failures} consecutive failed requests ({error})")
            raise LinkDown(self.url) from error
        assert error is not None
        raise error
