"""An emulated NXT brick running the stock LEGO firmware, reachable over a pty or ``socket://`` (paper §2.1).

:class:`EmulatedBrick` answers LCP direct commands with the same bytes as a real brick (docs/nxt.md,
"firmware behaviour worth emulating"): no reply when bit 7 of the type byte is set, 0xBE for an unknown
opcode, 0xC0 with a zero-filled payload for a bad port, ``valid = 0`` for ``valid_delay_s`` after
SETINPUTMODE, 0xE0 for LS commands on a port that is not lowspeed, 0x20 while an I2C transaction is
pending, 0xDD when no digital sensor acknowledges. Motors integrate tacho counts from power (speed
regulation: power % of ``max_speed_dps``) and honour tacho limits. Sensors (touch, HiTechnic compass,
HiTechnic accelerometer, LEGO ultrasonic) and motors can be plugged and unplugged while it runs.

:class:`BrickServer` carries the brick's telegrams over a pty (a tty path like ``/dev/rfcomm0``) or a TCP
socket (``socket://127.0.0.1:port``) with a reply latency (default 30 ms, as over Bluetooth) and fault
injection by rate or by script: ``drop`` (no reply), ``corrupt`` (one byte of the framed reply flipped),
``stall`` (the brick freezes for ``stall_s`` before replying) and ``disconnect`` (TCP: the connection is
closed; pty: the brick goes silent for ``disconnect_s``, as a Bluetooth link out of range).

``python -m curiotorch.envs.nxt.emulator`` runs the paper's robot standalone and prints the port to use;
lines on stdin such as ``unplug S3``, ``plug S3 accelerometer``, ``unplug-motor B`` reconfigure it;
Ctrl-C stops it (so does Ctrl-D at a terminal; with stdin not a terminal it serves until interrupted).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import random
import select
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from curiotorch.envs.nxt import lcp

log = logging.getLogger(__name__)

FAULT_KINDS = ("drop", "corrupt", "stall", "disconnect")

# ---------------------------------------------------------------------------------------------- devices


class I2CDevice:
    """A digital sensor at I2C address 0x02; identity registers 0x00 version, 0x08 vendor, 0x10 type."""

    kind = "i2c"
    version = "V1.0"
    vendor = ""
    device_type = ""

    def __init__(self) -> None:
        self.registers = bytearray(256)
        self.registers[0x00:0x08] = self.version.encode().ljust(8, b"\x00")
        self.registers[0x08:0x10] = self.vendor.encode().ljust(8, b"\x00")
        self.registers[0x10:0x18] = self.device_type.encode().ljust(8, b"\x00")

    def update(self) -> None:
        """Refresh the measurement registers from the device's state."""

    def read(self, register: int, n: int) -> bytes:
        self.update()
        return bytes(self.registers[register : register + n]).ljust(n, b"\x00")

    def write(self, register: int, data: bytes) -> None:
        if register >= 0x40:  # identity registers are read-only; writes past 0xFF are lost
            data = data[: 256 - register]
            self.registers[register : register + len(data)] = data


class Compass(I2CDevice):
    """HiTechnic compass (NMC1034): 0x42 heading/2, 0x43 one-degree adder, 0x44-0x45 heading u16 LE."""

    kind = "compass"
    version = "V1.23"
    vendor = "HiTechnc"
    device_type = "Compass "

    def __init__(self, heading: float = 0.0) -> None:
        super().__init__()
        self.heading = heading

    def update(self) -> None:
        h = round(self.heading) % 360
        self.registers[0x42] = h // 2
        self.registers[0x43] = h % 2
        self.registers[0x44:0x46] = h.to_bytes(2, "little")


class Accelerometer(I2CDevice):
    """HiTechnic acceleration/tilt (NAC1040): 0x42-0x44 X Y Z upper 8 bits (signed), 0x45-0x47 lower 2."""

    kind = "accelerometer"
    version = "V1.1"
    vendor = "HiTechnc"
    device_type = "Accel.  "

    def __init__(self, counts: tuple[float, float, float] = (0.0, 0.0, 200.0)) -> None:
        super().__init__()
        self.counts = counts

    def update(self) -> None:
        for i, c in enumerate(self.counts):
            v = max(-512, min(511, round(c)))
            self.registers[0x42 + i] = (v >> 2) & 0xFF
            self.registers[0x45 + i] = v & 0x03


class Ultrasonic(I2CDevice):
    """LEGO ultrasonic sensor: distance in cm at 0x42."""

    kind = "ultrasonic"
    vendor = "LEGO"
    device_type = "Sonar"

    def __init__(self, distance_cm: float = 255.0) -> None:
        super().__init__()
        self.distance_cm = distance_cm

    def update(self) -> None:
        self.registers[0x42] = max(0, min(255, round(self.distance_cm)))


class Touch:
    """LEGO touch sensor (analog): raw A/D ≈ 1023 released, ``pressed_raw`` pressed (the paper: ad1:18)."""

    kind = "touch"

    def __init__(self, pressed: bool = False, pressed_raw: int = 18) -> None:
        self.pressed = pressed
        self.pressed_raw = pressed_raw

    def raw(self) -> int:
        return self.pressed_raw if self.pressed else 1023


DEVICE_CLASSES: dict[str, type] = {
    "touch": Touch,
    "compass": Compass,
    "accelerometer": Accelerometer,
    "ultrasonic": Ultrasonic,
}


def make_device(kind: str):
    try:
        return DEVICE_CLASSES[kind]()
    except KeyError:
        raise ValueError(f"unknown device kind {kind!r}; valid: {sorted(DEVICE_CLASSES)}") from None


@dataclass
class Motor:
    """An output port's state as GETOUTPUTSTATE reports it, plus whether a motor is plugged in."""

    plugged: bool = True
    power: int = 0
    mode: int = 0
    regulation: int = 0
    turn: int = 0
    run_state: int = 0
    tacho_limit: int = 0
    tacho: float = 0.0
    block_tacho: float = 0.0
    rotation: float = 0.0
    limit_start: float = 0.0

    def running(self) -> bool:
        return bool(self.mode & lcp.MOTORON) and self.run_state != lcp.RUN_IDLE and self.power != 0

    def move(self, delta: float) -> None:
        """Advance the encoder by ``delta`` degrees, honouring the tacho limit."""
        if self.tacho_limit:
            left = self.tacho_limit - abs(self.tacho - self.limit_start)
            if abs(delta) >= left:
                delta = math.copysign(max(0.0, left), delta)
                self.run_state, self.power = lcp.RUN_IDLE, 0
        self.tacho += delta
        self.block_tacho += delta
        self.rotation += delta


@dataclass
class InputPort:
    sensor_type: int = lcp.TYPE_NONE
    sensor_mode: int = lcp.MODE_RAW
    mode_time: float = -1e9
    device: object | None = None
    ls_state: str = "idle"  # idle | pending | done | error
    ls_due: float = 0.0
    ls_data: bytes = b""


# ------------------------------------------------------------------------------------------------ brick


class EmulatedBrick:
    """The firmware's direct-command interpreter over an emulated robot; thread-safe.

    ``handle(telegram)`` returns the reply telegram, or None for a no-reply command. The default world is
    the paper's robot: the turntable motor (A) turns the compass heading (``turntable_ratio`` degrees of
    heading per motor degree); the arm motor (B) drives a crank so the arm oscillates ±``arm_amplitude_deg``;
    the accelerometer on the arm sees gravity tilt with the arm; the touch sensor is pressed when the arm
    is beyond ``touch_angle_deg``. Subclasses (the twin) override :meth:`advance`.
    """

    def __init__(
        self,
        devices: dict[int, str | None] | None = None,
        motors: tuple[bool, bool, bool] = (True, True, False),
        max_speed_dps: float = 1000.0,
        valid_delay_s: float = 0.02,
        i2c_byte_s: float = 0.0002,
        turntable_ratio: float = 1 / 3,
        arm_amplitude_deg: float = 40.0,
        touch_angle_deg: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if devices is None:
            devices = {0: "touch", 1: "compass", 2: "accelerometer", 3: None}
        self.lock = threading.RLock()
        self.clock = clock
        self.max_speed_dps = max_speed_dps
        self.valid_delay_s = valid_delay_s
        self.i2c_byte_s = i2c_byte_s
        self.turntable_ratio = turntable_ratio
        self.arm_amplitude_deg = arm_amplitude_deg
        self.touch_angle_deg = touch_angle_deg
        self.motors = [Motor(plugged=p) for p in motors]
        self.motor_faults: dict[int, tuple[str, float]] = {}  # output port -> (kind, fraction)
        self.sensor_faults: dict[int, tuple[str, float, Any]] = {}  # input port -> (kind, level, held)
        self.inputs = [InputPort() for _ in range(4)]
        for port, kind in devices.items():
            if kind:
                self.inputs[port].device = make_device(kind)
        self.millivolts = 8100
        self.sleep_limit_ms = 600_000
        self.last_time = self.clock()
        self.requests = 0
        self.internal_errors = 0
        self.counts: dict[int, int] = {}
        self.name = "NXT"
        self.bt_address = bytes.fromhex("001653000001")
        self.free_flash = 110_000
        self.firmware = (1, 31)  # stock LEGO firmware 1.31 ...
        self.protocol = (1, 124)  # ... speaking LCP protocol 1.124

    # ---- reconfiguration
    def plug(self, port: int, kind: str) -> None:
        with self.lock:
            self.inputs[port].device = make_device(kind)

    def unplug(self, port: int) -> None:
        with self.lock:
            self.inputs[port].device = None

    def plug_motor(self, port: int) -> None:
        with self.lock:
            self.motors[port].plugged = True

    def unplug_motor(self, port: int) -> None:
        with self.lock:
            self.motors[port].plugged = False

    # ---- faults (a part broken while it stays plugged in; curiotorch/envs/faults.py for the arm)
    def break_motor(self, port: int, kind: str, fraction: float = 0.5) -> None:
        """Break the motor on output ``port``: ``weakened`` (turns at ``fraction`` of its speed: the
        emulated world has no load, so less torque is less speed), ``stalled`` or ``dead`` (its encoder
        stays still while powered), ``reversed`` (turns the other way)."""
        if kind not in ("weakened", "stalled", "dead", "reversed"):
            raise ValueError(f"unknown motor fault {kind!r}; valid: weakened, stalled, dead, reversed")
        with self.lock:
            self.motor_faults[port] = (kind, float(fraction))

    def break_sensor(self, port: int, kind: str, level: float = 0.0) -> None:
        """Break the sensor on input ``port``: ``stuck`` (keeps its current reading) or ``dead`` (reads a
        constant, ``level`` of its range: heading 0–359, counts −512–511, touch A/D 0–1023). (Drifting and
        noisy sensors are the arm's, carried to the twin's brick through its registers.)"""
        if kind not in ("stuck", "dead"):
            raise ValueError(f"unknown sensor fault {kind!r} of the emulated brick; valid: stuck, dead")
        with self.lock:
            self.sensor_faults[port] = (kind, float(level), None)

    def repair(self, port: int, motor: bool) -> None:
        """Mend the motor (``motor``) or the sensor on ``port``."""
        with self.lock:
            (self.motor_faults if motor else self.sensor_faults).pop(port, None)

    def _broken_sensors(self) -> None:
        for port, (kind, level, held) in list(self.sensor_faults.items()):
            d = self.inputs[port].device
            if isinstance(d, Compass):
                value = d.heading if kind == "stuck" else level * 359
                value = held if held is not None else value
                d.heading = value
            elif isinstance(d, Accelerometer):
                value = d.counts if kind == "stuck" else (-512 + level * 1023,) * 3
                value = held if held is not None else value
                d.counts = value
            elif isinstance(d, Touch):
                value = d.pressed if kind == "stuck" else level * 1023 < 512
                value = held if held is not None else value
                d.pressed = value
            else:
                continue
            self.sensor_faults[port] = (kind, level, value)

    # ---- physics
    def advance(self, now: float) -> None:
        """Integrate the motors over the time since the last call and update the world's sensors."""
        dt = max(0.0, now - self.last_time)
        self.last_time = now
        for port, m in enumerate(self.motors):
            if m.plugged and m.running():
                delta = m.power / 100.0 * self.max_speed_dps * dt
                fault = self.motor_faults.get(port)
                if fault is not None:
                    kind, fraction = fault
                    delta = {"weakened": delta * fraction, "reversed": -delta}.get(kind, 0.0)
                m.move(delta)
        a, b = self.motors[0].tacho, self.motors[1].tacho
        arm = self.arm_amplitude_deg * math.sin(math.radians(b))
        for port in self.inputs:
            d = port.device
            if isinstance(d, Compass):
                d.heading = (a * self.turntable_ratio) % 360
            elif isinstance(d, Accelerometer):
                t = math.radians(arm)
                d.counts = (200.0 * math.sin(t), 0.0, 200.0 * math.cos(t))
            elif isinstance(d, Touch):
                d.pressed = arm > self.touch_angle_deg
        if self.sensor_faults:
            self._broken_sensors()

    # ---- interpreter
    def handle(self, telegram: bytes) -> bytes | None:
        """The reply to ``telegram`` (None when no reply is due). Never raises: a telegram the interpreter
        cannot handle gets the firmware's error status, and an internal failure (a bug) is answered with
        0xBD "request failed", logged and counted in ``internal_errors``."""
        with self.lock:
            self.requests += 1
            try:
                return self._handle(telegram)
            except Exception:
                self.internal_errors += 1
                log.exception("emulated brick: internal error on telegram %s", bytes(telegram).hex(" "))
                if len(telegram) >= 2 and not telegram[0] & lcp.NO_REPLY_BIT:
                    return lcp.encode_reply(telegram[1], lcp.RequestFailedError.status)
                return None

    def _handle(self, telegram: bytes) -> bytes | None:
        try:
            req = lcp.decode_request(telegram)
        except lcp.UnknownOpcodeError:
            if telegram[0] & lcp.NO_REPLY_BIT:
                return None
            return lcp.encode_reply(telegram[1], lcp.UnknownOpcodeError.status)
        except lcp.ProtocolError:
            if len(telegram) >= 2 and not telegram[0] & lcp.NO_REPLY_BIT:
                return lcp.encode_reply(telegram[1], lcp.BadPacketError.status)
            return None
        self.counts[req.opcode] = self.counts.get(req.opcode, 0) + 1
        now = self.clock()
        self.advance(now)
        reply = self._execute(req, now)
        return reply if req.reply else None

    def _execute(self, req: lcp.Request, now: float) -> bytes:
        op, f = req.opcode, req.fields
        bad = lcp.IllegalValueError.status
        if op == lcp.SETOUTPUTSTATE:
            ports = range(3) if f["port"] == lcp.OUT_ALL else [f["port"]]
            if f["port"] != lcp.OUT_ALL and f["port"] > 2:
                return lcp.encode_reply(op, bad)
            for p in ports:
                m = self.motors[p]
                m.power, m.mode, m.regulation = f["power"], f["mode"], f["regulation"]
                m.turn, m.run_state, m.tacho_limit = f["turn"], f["run_state"], f["tacho_limit"]
                m.limit_start = m.tacho
            return lcp.encode_reply(op)
        if op == lcp.SETINPUTMODE:
            if f["port"] > 3:
                return lcp.encode_reply(op, bad)
            p = self.inputs[f["port"]]
            p.sensor_type, p.sensor_mode, p.mode_time = f["sensor_type"], f["sensor_mode"], now
            p.ls_state = "idle"
            return lcp.encode_reply(op)
        if op == lcp.GETOUTPUTSTATE:
            if f["port"] > 2:
                return lcp.encode_reply(op, bad)
            m = self.motors[f["port"]]
            return lcp.encode_reply(
                op, port=f["port"], power=m.power, mode=m.mode, regulation=m.regulation, turn=m.turn,
                run_state=m.run_state, tacho_limit=m.tacho_limit, tacho_count=round(m.tacho),
                block_tacho_count=round(m.block_tacho), rotation_count=round(m.rotation),
            )
        if op == lcp.GETINPUTVALUES:
            if f["port"] > 3:
                return lcp.encode_reply(op, bad)
            return self._input_values(f["port"], now)
        if op == lcp.RESETMOTORPOSITION:
            if f["port"] > 2:
                return lcp.encode_reply(op, bad)
            m = self.motors[f["port"]]
            if f["relative"]:
                m.block_tacho = 0.0
            else:
                m.rotation = 0.0
            return lcp.encode_reply(op)
        if op == lcp.GETBATTERYLEVEL:
            return lcp.encode_reply(op, millivolts=self.millivolts)
        if op == lcp.KEEPALIVE:
            return lcp.encode_reply(op, sleep_limit_ms=self.sleep_limit_ms)
        if op == lcp.GET_FIRMWARE_VERSION:
            return lcp.encode_reply(op, protocol_minor=self.protocol[1], protocol_major=self.protocol[0],
                                    firmware_minor=self.firmware[1], firmware_major=self.firmware[0])
        if op == lcp.GET_DEVICE_INFO:
            return lcp.encode_reply(op, name=self.name.encode("ascii")[:14], bt_address=self.bt_address,
                                    signal_strength=0, free_flash=self.free_flash)
        # lowspeed (I2C) commands
        if f["port"] > 3:
            return lcp.encode_reply(op, bad)
        p = self.inputs[f["port"]]
        if p.sensor_type not in (lcp.TYPE_LOWSPEED, lcp.TYPE_LOWSPEED_9V):
            return lcp.encode_reply(op, lcp.ChannelNotReadyError.status)
        if p.ls_state == "pending" and now >= p.ls_due:
            p.ls_state = "done" if p.ls_data is not None else "error"
        if op == lcp.LSWRITE:
            if p.ls_state == "pending":
                return lcp.encode_reply(op, lcp.PendingError.status)
            tx, rx = f["tx"], f["rx_len"]
            if len(tx) > lcp.LS_MAX or rx > lcp.LS_MAX:  # the firmware's I2C buffer holds 16 bytes
                return lcp.encode_reply(op, lcp.IllegalSizeError.status)
            dev = p.device
            if len(tx) < 1 or not isinstance(dev, I2CDevice) or tx[0] != lcp.I2C_ADDRESS:
                p.ls_data = None  # no acknowledgement: bus error once the transaction ends
            else:
                if len(tx) > 2:
                    dev.write(tx[1], tx[2:])
                p.ls_data = dev.read(tx[1], rx) if (rx and len(tx) >= 2) else b""
            p.ls_state = "pending"
            p.ls_due = now + (len(tx) + rx) * self.i2c_byte_s
            return lcp.encode_reply(op)
        if p.ls_state == "pending":
            return lcp.encode_reply(op, lcp.PendingError.status)
        if p.ls_state == "error":
            if op == lcp.LSREAD:
                p.ls_state = "idle"
            return lcp.encode_reply(op, lcp.BusError.status)
        data = p.ls_data if p.ls_state == "done" else b""
        if op == lcp.LSGETSTATUS:
            return lcp.encode_reply(op, bytes_ready=len(data))
        p.ls_state, p.ls_data = "idle", b""
        return lcp.encode_reply(op, bytes_read=len(data), data=data)

    def _input_values(self, port: int, now: float) -> bytes:
        p = self.inputs[port]
        valid = now - p.mode_time >= self.valid_delay_s and p.sensor_type != lcp.TYPE_NONE
        raw = 1023
        if p.sensor_type in (lcp.TYPE_LOWSPEED, lcp.TYPE_LOWSPEED_9V):
            raw = 0
        elif isinstance(p.device, Touch):
            raw = p.device.raw()
        normalized = raw
        if p.sensor_mode == lcp.MODE_BOOLEAN:
            scaled = 1 if raw < 512 else 0
        elif p.sensor_mode == lcp.MODE_PCTFULLSCALE:
            scaled = (1023 - raw) * 100 // 1023
        else:
            scaled = raw
        if not valid:
            raw = normalized = scaled = 0
        return lcp.encode_reply(
            lcp.GETINPUTVALUES, port=port, valid=valid, calibrated=False, sensor_type=p.sensor_type,
            sensor_mode=p.sensor_mode, raw=raw, normalized=normalized, scaled=scaled, calibrated_value=scaled,
        )


# ------------------------------------------------------------------------------------------------- server


@dataclass
class Faults:
    """Fault injection: ``rates`` (probability per reply of each kind) and ``script`` (request number ->
    kind, numbering every telegram the server receives from 1). ``corrupt_header`` restricts corrupted
    bytes to the length prefix and the type/opcode/status bytes (a payload byte flip is undetectable in
    LCP, which has no checksum)."""

    rates: dict[str, float] = field(default_factory=dict)
    script: dict[int, str] = field(default_factory=dict)
    seed: int = 0
    stall_s: float = 1.0
    disconnect_s: float = 1.0
    corrupt_header: bool = False

    def __post_init__(self) -> None:
        for k in list(self.rates) + list(self.script.values()):
            if k not in FAULT_KINDS:
                raise ValueError(f"unknown fault kind {k!r}; valid: {FAULT_KINDS}")
        self.rng = random.Random(self.seed)

    def pick(self, n: int) -> str | None:
        if n in self.script:
            return self.script[n]
        for kind in FAULT_KINDS:
            rate = self.rates.get(kind, 0.0)
            if rate and self.rng.random() < rate:
                return kind
        return None


class BrickServer:
    """Serves an :class:`EmulatedBrick` over ``transport`` ``"pty"`` or ``"tcp"`` in a daemon thread.

    ``url`` is what to give pyserial (the pty's tty path or ``socket://127.0.0.1:PORT``). ``latency_s`` is
    added before every reply. ``injected`` counts the faults injected so far by kind.
    """

    def __init__(
        self,
        brick: EmulatedBrick | None = None,
        transport: str = "pty",
        latency_s: float = 0.03,
        faults: Faults | None = None,
        host: str = "127.0.0.1",
        tcp_port: int = 0,
    ) -> None:
        if transport not in ("pty", "tcp"):
            raise ValueError(f"transport must be 'pty' or 'tcp', not {transport!r}")
        self.brick = brick or EmulatedBrick()
        self.transport = transport
        self.latency_s = latency_s
        self.faults = faults or Faults()
        self.injected = dict.fromkeys(FAULT_KINDS, 0)
        self.received = 0
        self.errors = 0
        self._stop = threading.Event()
        self._silent_until = 0.0
        self._wake_r, self._wake_w = socket.socketpair()  # select()able on every OS (Windows too)
        if transport == "pty":
            import tty  # POSIX only

            self._master, self._slave = os.openpty()
            tty.setraw(self._slave)
            self.url = os.ttyname(self._slave)
            self._listener = None
        else:
            self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._listener.bind((host, tcp_port))
            self._listener.listen(1)
            self.url = f"socket://{host}:{self._listener.getsockname()[1]}"
        self._thread = threading.Thread(target=self._serve, name="nxt-emulator", daemon=True)

    def start(self) -> BrickServer:
        self._thread.start()
        return self

    def __enter__(self) -> BrickServer:
        return self.start() if not self._thread.is_alive() else self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._wake_w.send(b"x")
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        for sock in (self._wake_r, self._wake_w):
            sock.close()
        if self._listener is None:
            os.close(self._master)
            os.close(self._slave)
        else:
            self._listener.close()

    # ---- serving loop
    def _serve(self) -> None:
        if self._listener is None:
            self._serve_stream(
                read=lambda: os.read(self._master, 4096), write=lambda b: os.write(self._master, b),
                fd=self._master, closable=False,
            )
            return
        while not self._stop.is_set():
            ready, _, _ = select.select([self._listener, self._wake_r], [], [])
            if self._wake_r in ready:
                return
            conn, _ = self._listener.accept()
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                self._serve_stream(read=lambda c=conn: c.recv(4096), write=lambda b, c=conn: c.sendall(b),
                                   fd=conn.fileno(), closable=True)
            finally:
                conn.close()

    def _answer(self, telegram: bytes) -> bytes | None:
        """The brick's reply; a subclass's failure (e.g. the twin's world) is answered 0xBD, never fatal."""
        try:
            return self.brick.handle(telegram)
        except Exception:
            self.errors += 1
            log.exception("emulated brick server: error on telegram %s", bytes(telegram).hex(" "))
            if len(telegram) >= 2 and not telegram[0] & lcp.NO_REPLY_BIT:
                return lcp.encode_reply(telegram[1], lcp.RequestFailedError.status)
            return None

    def _serve_stream(self, read, write, fd: int, closable: bool) -> None:
        deframer = lcp.Deframer()
        while not self._stop.is_set():
            ready, _, _ = select.select([fd, self._wake_r], [], [])
            if self._wake_r in ready:
                return
            try:
                data = read()
            except OSError:
                return
            if not data:
                return  # client closed the connection
            received_at = time.monotonic()
            if received_at < self._silent_until:
                deframer.clear()
                continue
            try:
                telegrams = deframer.feed(data)
            except lcp.ProtocolError:
                deframer.clear()  # garbage on the line: resynchronise on the next write
                continue
            for telegram in telegrams:
                self.received += 1
                fault = self.faults.pick(self.received)
                reply = self._answer(telegram)
                if fault == "disconnect":
                    self.injected[fault] += 1
                    if closable:
                        return
                    self._silent_until = time.monotonic() + self.faults.disconnect_s
                    deframer.clear()
                    break
                if reply is None:
                    continue
                if fault is not None:
                    self.injected[fault] += 1
                if fault == "drop":
                    continue
                out = bytearray(lcp.frame(reply))
                if fault == "corrupt":
                    positions = [0, 1, 2, 3, 4] if self.faults.corrupt_header else range(len(out))
                    i = self.faults.rng.choice(list(positions))
                    out[i] ^= self.faults.rng.randrange(1, 256)
                delay = self.latency_s + (self.faults.stall_s if fault == "stall" else 0.0)
                wait = received_at + delay - time.monotonic()
                if wait > 0 and self._stop.wait(wait):
                    return
                try:
                    write(bytes(out))
                except OSError:
                    return


# ---------------------------------------------------------------------------------------------------- CLI

_PORTS = {"S1": 0, "S2": 1, "S3": 2, "S4": 3, "A": 0, "B": 1, "C": 2}


def _command(brick: EmulatedBrick, line: str) -> str:
    words = line.split()
    if not words:
        return ""
    try:
        if words[0] == "plug" and len(words) == 3:
            brick.plug(_PORTS[words[1].upper()], words[2])
        elif words[0] == "unplug" and len(words) == 2:
            brick.unplug(_PORTS[words[1].upper()])
        elif words[0] == "plug-motor" and len(words) == 2:
            brick.plug_motor(_PORTS[words[1].upper()])
        elif words[0] == "unplug-motor" and len(words) == 2:
            brick.unplug_motor(_PORTS[words[1].upper()])
        else:
            return "commands: plug S1..S4 KIND | unplug S1..S4 | plug-motor A..C | unplug-motor A..C"
    except (KeyError, ValueError) as e:
        return f"error: {e}"
    return "ok"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Emulated LEGO NXT brick (stock firmware, direct commands).")
    ap.add_argument("--transport", choices=["pty", "tcp"], default="pty")
    ap.add_argument("--tcp-port", type=int, default=0, help="TCP port for --transport tcp (0 = any free)")
    ap.add_argument("--latency-ms", type=float, default=30.0)
    for kind in FAULT_KINDS:
        ap.add_argument(f"--{kind}-rate", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    rates = {k: getattr(a, f"{k}_rate") for k in FAULT_KINDS if getattr(a, f"{k}_rate")}
    server = BrickServer(transport=a.transport, latency_s=a.latency_ms / 1000, tcp_port=a.tcp_port,
                         faults=Faults(rates=rates, seed=a.seed)).start()
    print(f"emulated NXT brick listening; pass env.port={server.url} "
          f"(e.g. python -m curiotorch.train env=nxt env.port={server.url})", flush=True)
    print("type 'plug S4 ultrasonic', 'unplug S3', 'unplug-motor B', ...; Ctrl-D/Ctrl-C stops", flush=True)
    try:
        for line in sys.stdin:
            msg = _command(server.brick, line)
            if msg:
                print(msg, flush=True)
        if not sys.stdin.isatty():
            threading.Event().wait()  # stdin closed (e.g. run in the background): serve until killed
    except KeyboardInterrupt:
        pass
    finally:
        server.close()


if __name__ == "__main__":
    main()
