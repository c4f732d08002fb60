"""LEGO Communication Protocol (LCP) codec: the stock NXT firmware's direct commands (paper §2.1).

Written from LEGO's NXT Bluetooth Developer Kit (the direct-command protocol as quoted by clients and
the firmware source); no code from nxt-python (GPL-3.0).

A *telegram* is ``type opcode fields…`` (at most 64 bytes); over Bluetooth each telegram is preceded by its
length as 2 bytes little-endian (:func:`frame`, :class:`Deframer`). Requests are built by the ``encode_*``
functions and decoded by :func:`decode_request` (the emulated brick's side); replies are built by
:func:`encode_reply` and decoded by :func:`decode_reply`, which is strict: a reply that is short, long, of the
wrong type, for another opcode or with an unknown status raises :class:`ProtocolError`; a known non-zero
status raises the :class:`StatusError` subclass named after it. Nothing is guessed.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, ClassVar

# ---------------------------------------------------------------------------------------------- constants
DIRECT_REPLY = 0x00
DIRECT_NO_REPLY = 0x80
SYSTEM_REPLY = 0x01
SYSTEM_NO_REPLY = 0x81
REPLY = 0x02
NO_REPLY_BIT = 0x80

MAX_TELEGRAM = 64  # bytes, type byte included, length prefix excluded
LS_MAX = 16  # LSWRITE tx/rx bytes

SETOUTPUTSTATE = 0x04
SETINPUTMODE = 0x05
GETOUTPUTSTATE = 0x06
GETINPUTVALUES = 0x07
RESETMOTORPOSITION = 0x0A
GETBATTERYLEVEL = 0x0B
KEEPALIVE = 0x0D
LSGETSTATUS = 0x0E
LSWRITE = 0x0F
LSREAD = 0x10
# system commands (type byte 0x01 / 0x81) that clients send when they connect
GET_FIRMWARE_VERSION = 0x88
GET_DEVICE_INFO = 0x9B
SYSTEM_OPCODES = (GET_FIRMWARE_VERSION, GET_DEVICE_INFO)

OPCODE_NAMES = {
    SETOUTPUTSTATE: "SETOUTPUTSTATE",
    SETINPUTMODE: "SETINPUTMODE",
    GETOUTPUTSTATE: "GETOUTPUTSTATE",
    GETINPUTVALUES: "GETINPUTVALUES",
    RESETMOTORPOSITION: "RESETMOTORPOSITION",
    GETBATTERYLEVEL: "GETBATTERYLEVEL",
    KEEPALIVE: "KEEPALIVE",
    LSGETSTATUS: "LSGETSTATUS",
    LSWRITE: "LSWRITE",
    LSREAD: "LSREAD",
    GET_FIRMWARE_VERSION: "GET_FIRMWARE_VERSION",
    GET_DEVICE_INFO: "GET_DEVICE_INFO",
}

# output ports, modes, regulation, run state
OUT_A, OUT_B, OUT_C, OUT_ALL = 0, 1, 2, 0xFF
MOTORON, BRAKE, REGULATED = 0x01, 0x02, 0x04
REG_IDLE, REG_SPEED, REG_SYNC = 0, 1, 2
RUN_IDLE, RUN_RAMPUP, RUN_RUNNING, RUN_RAMPDOWN = 0x00, 0x10, 0x20, 0x40

# sensor types and modes
TYPE_NONE = 0x00
TYPE_SWITCH = 0x01
TYPE_LIGHT_ACTIVE = 0x05
TYPE_LIGHT_INACTIVE = 0x06
TYPE_SOUND_DB = 0x07
TYPE_SOUND_DBA = 0x08
TYPE_LOWSPEED = 0x0A
TYPE_LOWSPEED_9V = 0x0B
MODE_RAW = 0x00
MODE_BOOLEAN = 0x20
MODE_TRANSITIONCNT = 0x40
MODE_PCTFULLSCALE = 0x80

I2C_ADDRESS = 0x02  # default address byte of digital sensors

# ------------------------------------------------------------------------------------------------ errors


class LCPError(Exception):
    """Base class of every LCP error (protocol or status)."""


class ProtocolError(LCPError):
    """A telegram that does not follow the protocol (truncated, oversized, mismatched, unknown)."""


class StatusError(LCPError):
    """A well-formed reply whose status byte is not 0x00; subclasses name each status."""

    status: ClassVar[int] = -1
    description: ClassVar[str] = "error"

    def __init__(self, opcode: int, reply: Any = None) -> None:
        self.opcode = opcode
        self.reply = reply
        name = OPCODE_NAMES.get(opcode, f"0x{opcode:02X}")
        super().__init__(f"{name}: status 0x{self.status:02X} ({self.description})")


def _status_class(name: str, status: int, description: str) -> type[StatusError]:
    return type(name, (StatusError,), {"status": status, "description": description, "__doc__": description})


PendingError = _status_class("PendingError", 0x20, "pending communication transaction in progress")
MailboxEmptyError = _status_class("MailboxEmptyError", 0x40, "specified mailbox queue is empty")
RequestFailedError = _status_class("RequestFailedError", 0xBD, "request failed")
UnknownOpcodeError = _status_class("UnknownOpcodeError", 0xBE, "unknown command opcode")
BadPacketError = _status_class("BadPacketError", 0xBF, "insane packet")
IllegalValueError = _status_class("IllegalValueError", 0xC0, "data contains out-of-range values")
BusError = _status_class("BusError", 0xDD, "communication bus error")
BufferFullError = _status_class("BufferFullError", 0xDE, "no free memory in communication buffer")
ChannelInvalidError = _status_class("ChannelInvalidError", 0xDF, "specified channel/connection is not valid")
ChannelNotReadyError = _status_class(
    "ChannelNotReadyError", 0xE0, "specified channel/connection not configured or busy"
)
NoProgramError = _status_class("NoProgramError", 0xEC, "no active program")
IllegalSizeError = _status_class("IllegalSizeError", 0xED, "illegal size specified")
BadMailboxError = _status_class("BadMailboxError", 0xEE, "illegal mailbox queue ID specified")
BadFieldError = _status_class("BadFieldError", 0xEF, "attempted to access invalid field of a structure")
OutOfMemoryError = _status_class("OutOfMemoryError", 0xFB, "insufficient memory available")
BadArgumentsError = _status_class("BadArgumentsError", 0xFF, "bad arguments")

STATUS_ERRORS: dict[int, type[StatusError]] = {
    c.status: c
    for c in (
        PendingError,
        MailboxEmptyError,
        RequestFailedError,
        UnknownOpcodeError,
        BadPacketError,
        IllegalValueError,
        BusError,
        BufferFullError,
        ChannelInvalidError,
        ChannelNotReadyError,
        NoProgramError,
        IllegalSizeError,
        BadMailboxError,
        BadFieldError,
        OutOfMemoryError,
        BadArgumentsError,
    )
}
STATUS_OK = 0x00

# ------------------------------------------------------------------------------------------------ layouts
# struct formats of the fields after ``type opcode`` (requests) and after ``02 opcode status`` (replies).
REQUEST_FIELDS: dict[int, tuple[str, tuple[str, ...]]] = {
    SETOUTPUTSTATE: ("<BbBBbBI", ("port", "power", "mode", "regulation", "turn", "run_state", "tacho_limit")),
    SETINPUTMODE: ("<BBB", ("port", "sensor_type", "sensor_mode")),
    GETOUTPUTSTATE: ("<B", ("port",)),
    GETINPUTVALUES: ("<B", ("port",)),
    RESETMOTORPOSITION: ("<B?", ("port", "relative")),
    GETBATTERYLEVEL: ("<", ()),
    KEEPALIVE: ("<", ()),
    LSGETSTATUS: ("<B", ("port",)),
    LSWRITE: ("<BBB", ("port", "tx_len", "rx_len")),  # followed by tx_len data bytes
    LSREAD: ("<B", ("port",)),
    GET_FIRMWARE_VERSION: ("<", ()),
    GET_DEVICE_INFO: ("<", ()),
}
REPLY_FIELDS: dict[int, tuple[str, tuple[str, ...]]] = {
    SETOUTPUTSTATE: ("<", ()),
    SETINPUTMODE: ("<", ()),
    GETOUTPUTSTATE: (
        "<BbBBbBIiii",
        (
            "port",
            "power",
            "mode",
            "regulation",
            "turn",
            "run_state",
            "tacho_limit",
            "tacho_count",
            "block_tacho_count",
            "rotation_count",
        ),
    ),
    GETINPUTVALUES: (
        "<B??BBHHhh",
        ("port", "valid", "calibrated", "sensor_type", "sensor_mode", "raw", "normalized", "scaled",
         "calibrated_value"),
    ),
    RESETMOTORPOSITION: ("<", ()),
    GETBATTERYLEVEL: ("<H", ("millivolts",)),
    KEEPALIVE: ("<I", ("sleep_limit_ms",)),
    LSGETSTATUS: ("<B", ("bytes_ready",)),
    LSWRITE: ("<", ()),
    LSREAD: ("<B16s", ("bytes_read", "data")),
    # LEGO Bluetooth Developer Kit: protocol version minor, major; firmware version minor, major (7 bytes)
    GET_FIRMWARE_VERSION: ("<BBBB", ("protocol_minor", "protocol_major", "firmware_minor", "firmware_major")),
    # name (15 bytes, NUL-terminated), Bluetooth address (7), signal strength, free user flash (33 bytes)
    GET_DEVICE_INFO: ("<15s7sII", ("name", "bt_address", "signal_strength", "free_flash")),
}
REPLY_LENGTH = {op: 3 + struct.calcsize(fmt) for op, (fmt, _) in REPLY_FIELDS.items()}


@dataclass(frozen=True)
class Request:
    """A decoded direct-command request: its opcode, whether a reply is wanted, and its fields."""

    opcode: int
    reply: bool
    fields: dict[str, Any]


@dataclass(frozen=True)
class Reply:
    """A decoded reply: opcode, status (always 0 when returned by :func:`decode_reply`) and fields."""

    opcode: int
    status: int
    fields: dict[str, Any]

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["fields"][name]
        except KeyError:
            raise AttributeError(name) from None


# -------------------------------------------------------------------------------------------------- framing


def frame(telegram: bytes) -> bytes:
    """Prefix a telegram with its 2-byte little-endian length (Bluetooth framing)."""
    if not 1 <= len(telegram) <= MAX_TELEGRAM:
        raise ProtocolError(f"telegram of {len(telegram)} bytes: must be 1..{MAX_TELEGRAM}")
    return struct.pack("<H", len(telegram)) + telegram


class Deframer:
    """Incremental splitter of a byte stream into telegrams; never mis-frames on short reads.

    ``feed(data)`` returns the telegrams completed so far. A length of 0 or above 64 raises
    :class:`ProtocolError` (the stream is then out of sync: call :meth:`clear`).
    """

    def __init__(self) -> None:
        self.buffer = bytearray()

    def clear(self) -> None:
        self.buffer.clear()

    def needed(self) -> int:
        """Bytes still missing for the next complete telegram (at least 1 when nothing is buffered)."""
        if len(self.buffer) < 2:
            return 2 - len(self.buffer)
        n = self._length()
        return max(0, 2 + n - len(self.buffer))

    def _length(self) -> int:
        n = self.buffer[0] | (self.buffer[1] << 8)
        if not 1 <= n <= MAX_TELEGRAM:
            raise ProtocolError(f"frame length {n} out of range 1..{MAX_TELEGRAM} (stream out of sync)")
        return n

    def feed(self, data: bytes) -> list[bytes]:
        self.buffer += data
        out = []
        while len(self.buffer) >= 2:
            n = self._length()
            if len(self.buffer) < 2 + n:
                break
            out.append(bytes(self.buffer[2 : 2 + n]))
            del self.buffer[: 2 + n]
        return out


# ------------------------------------------------------------------------------------------------- requests


def _check_range(name: str, value: int, lo: int, hi: int) -> int:
    value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f"{name}={value} out of range {lo}..{hi}")
    return value


def encode_request(opcode: int, reply: bool = True, **fields: Any) -> bytes:
    """Build a direct-command telegram (no length prefix) from its named fields."""
    if opcode not in REQUEST_FIELDS:
        raise ValueError(f"unknown opcode 0x{opcode:02X}")
    fmt, names = REQUEST_FIELDS[opcode]
    data = b""
    if opcode == LSWRITE:
        data = bytes(fields.pop("tx"))
        fields["tx_len"] = len(data)
        _check_range("tx_len", len(data), 0, LS_MAX)
        _check_range("rx_len", fields["rx_len"], 0, LS_MAX)
    missing = set(names) - set(fields)
    extra = set(fields) - set(names)
    if missing or extra:
        name = OPCODE_NAMES[opcode]
        raise ValueError(f"{name}: missing fields {sorted(missing)}, unexpected {sorted(extra)}")
    try:
        body = struct.pack(fmt, *(fields[n] for n in names))
    except struct.error as e:
        raise ValueError(f"{OPCODE_NAMES[opcode]}: {e}") from None
    if opcode in SYSTEM_OPCODES:
        head = SYSTEM_REPLY if reply else SYSTEM_NO_REPLY
    else:
        head = DIRECT_REPLY if reply else DIRECT_NO_REPLY
    telegram = bytes([head, opcode]) + body + data
    if len(telegram) > MAX_TELEGRAM:
        raise ValueError(f"telegram of {len(telegram)} bytes exceeds {MAX_TELEGRAM}")
    return telegram


def set_output_state(
    port: int,
    power: int,
    mode: int = MOTORON | BRAKE | REGULATED,
    regulation: int = REG_SPEED,
    turn: int = 0,
    run_state: int = RUN_RUNNING,
    tacho_limit: int = 0,
    reply: bool = False,
) -> bytes:
    _check_range("power", power, -100, 100)
    _check_range("turn", turn, -100, 100)
    return encode_request(
        SETOUTPUTSTATE, reply, port=port, power=power, mode=mode, regulation=regulation, turn=turn,
        run_state=run_state, tacho_limit=tacho_limit,
    )


def set_input_mode(port: int, sensor_type: int, sensor_mode: int, reply: bool = False) -> bytes:
    return encode_request(SETINPUTMODE, reply, port=port, sensor_type=sensor_type, sensor_mode=sensor_mode)


def get_output_state(port: int) -> bytes:
    return encode_request(GETOUTPUTSTATE, True, port=port)


def get_input_values(port: int) -> bytes:
    return encode_request(GETINPUTVALUES, True, port=port)


def reset_motor_position(port: int, relative: bool, reply: bool = False) -> bytes:
    return encode_request(RESETMOTORPOSITION, reply, port=port, relative=relative)


def get_battery_level() -> bytes:
    return encode_request(GETBATTERYLEVEL, True)


def keep_alive(reply: bool = True) -> bytes:
    return encode_request(KEEPALIVE, reply)


def ls_get_status(port: int) -> bytes:
    return encode_request(LSGETSTATUS, True, port=port)


def ls_write(port: int, tx: bytes, rx_len: int, reply: bool = False) -> bytes:
    return encode_request(LSWRITE, reply, port=port, tx=tx, rx_len=rx_len)


def ls_read(port: int) -> bytes:
    return encode_request(LSREAD, True, port=port)


def get_firmware_version() -> bytes:
    """System command GET FIRMWARE VERSION (``01 88``)."""
    return encode_request(GET_FIRMWARE_VERSION, True)


def get_device_info() -> bytes:
    """System command GET DEVICE INFO (``01 9B``)."""
    return encode_request(GET_DEVICE_INFO, True)


def decode_request(telegram: bytes) -> Request:
    """Decode a request telegram (a direct command, or one of :data:`SYSTEM_OPCODES` as a system command);
    :class:`ProtocolError` if it is malformed or of another type.

    An unknown opcode raises :class:`UnknownOpcodeError` (the brick answers it with status 0xBE).
    """
    if len(telegram) < 2:
        raise ProtocolError(f"request of {len(telegram)} bytes: too short")
    if len(telegram) > MAX_TELEGRAM:
        raise ProtocolError(f"request of {len(telegram)} bytes exceeds {MAX_TELEGRAM}")
    head, opcode = telegram[0], telegram[1]
    if head in (SYSTEM_REPLY, SYSTEM_NO_REPLY):
        if opcode not in SYSTEM_OPCODES:
            raise UnknownOpcodeError(opcode)
    elif head not in (DIRECT_REPLY, DIRECT_NO_REPLY):
        raise ProtocolError(f"not a direct or system command: type byte 0x{head:02X}")
    elif opcode not in REQUEST_FIELDS or opcode in SYSTEM_OPCODES:
        raise UnknownOpcodeError(opcode)
    fmt, names = REQUEST_FIELDS[opcode]
    size = struct.calcsize(fmt)
    body = telegram[2:]
    if opcode == LSWRITE:
        if len(body) < size:
            raise ProtocolError(f"LSWRITE request truncated ({len(telegram)} bytes)")
        tx_len = body[1]
        if len(body) != size + tx_len:
            raise ProtocolError(f"LSWRITE request with tx_len {tx_len} has {len(body) - size} data bytes")
    elif len(body) != size:
        raise ProtocolError(f"{OPCODE_NAMES[opcode]} request has {len(telegram)} bytes, expected {2 + size}")
    fields = dict(zip(names, struct.unpack(fmt, body[:size]), strict=True))
    if opcode == LSWRITE:
        fields["tx"] = bytes(body[size:])
    return Request(opcode, not head & NO_REPLY_BIT, fields)


# -------------------------------------------------------------------------------------------------- replies


def encode_reply(opcode: int, status: int = STATUS_OK, **fields: Any) -> bytes:
    """Build a reply telegram. With a non-zero status and no fields the payload is zero-filled, as the
    firmware does for a bad port; ``encode_reply(op, 0xBE)`` for an unknown opcode is 3 bytes."""
    if opcode not in REPLY_FIELDS:
        return bytes([REPLY, opcode & 0xFF, status])
    fmt, names = REPLY_FIELDS[opcode]
    if status != STATUS_OK and not fields:
        return bytes([REPLY, opcode, status]) + bytes(struct.calcsize(fmt))
    if opcode == LSREAD and "data" in fields:
        fields = dict(fields)
        data = bytes(fields["data"])
        if len(data) > LS_MAX:
            raise ValueError("LSREAD data exceeds 16 bytes")
        fields["data"] = data.ljust(LS_MAX, b"\x00")
    missing = set(names) - set(fields)
    if missing:
        raise ValueError(f"{OPCODE_NAMES[opcode]} reply: missing fields {sorted(missing)}")
    return bytes([REPLY, opcode, status]) + struct.pack(fmt, *(fields[n] for n in names))


def decode_reply(telegram: bytes, opcode: int) -> Reply:
    """Decode the reply to a request with ``opcode``. Strict: see the module docstring.

    A non-zero status raises its :class:`StatusError` subclass; the firmware sends either the full-length
    zero-filled reply or a bare 3-byte ``02 op status``, and both are accepted for an error status only.
    """
    if opcode not in REPLY_FIELDS:
        raise ProtocolError(f"no reply layout for opcode 0x{opcode:02X}")
    name = OPCODE_NAMES[opcode]
    if len(telegram) < 3:
        raise ProtocolError(f"{name} reply truncated: {len(telegram)} bytes {telegram.hex(' ')}")
    if telegram[0] != REPLY:
        raise ProtocolError(f"{name} reply has type byte 0x{telegram[0]:02X}, expected 0x02")
    if telegram[1] != opcode:
        got = OPCODE_NAMES.get(telegram[1], f"0x{telegram[1]:02X}")
        raise ProtocolError(f"reply for {got} received while waiting for {name}")
    status = telegram[2]
    expected = REPLY_LENGTH[opcode]
    if status != STATUS_OK:
        cls = STATUS_ERRORS.get(status)
        if cls is None:
            raise ProtocolError(f"{name} reply with unknown status 0x{status:02X}")
        if len(telegram) not in (3, expected):
            raise ProtocolError(f"{name} error reply has {len(telegram)} bytes, expected 3 or {expected}")
        raise cls(opcode, telegram)
    if len(telegram) != expected:
        kind = "truncated" if len(telegram) < expected else "oversized"
        raise ProtocolError(f"{name} reply {kind}: {len(telegram)} bytes, expected {expected}")
    fmt, names = REPLY_FIELDS[opcode]
    fields = dict(zip(names, struct.unpack(fmt, telegram[3:]), strict=True))
    if opcode == LSREAD:
        n = fields["bytes_read"]
        if n > LS_MAX:
            raise ProtocolError(f"LSREAD reply claims {n} bytes read (max {LS_MAX})")
        fields["padding"] = fields["data"][n:]  # zeros from the firmware; anything else is corruption
        fields["data"] = fields["data"][:n]
    return Reply(opcode, status, fields)
