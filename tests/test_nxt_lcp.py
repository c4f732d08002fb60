"""Golden byte vectors and strict decoding of the LCP codec (NXT Bluetooth Developer Kit; docs/nxt.md)."""

import pytest

from curiotorch.envs.nxt import lcp

H = bytes.fromhex

# (request telegram built by the codec, expected bytes, decoded fields)
REQUESTS = [
    # the example from a published NXT client's unit tests
    (lambda: lcp.set_output_state(1, -100, lcp.MOTORON, lcp.REG_IDLE, -5, lcp.RUN_RUNNING, 0x04030201),
     H("80 04 01 9c 01 00 fb 20 01 02 03 04"),
     dict(port=1, power=-100, mode=1, regulation=0, turn=-5, run_state=0x20, tacho_limit=0x04030201)),
    (lambda: lcp.set_output_state(0, 75, reply=True), H("00 04 00 4b 07 01 00 20 00 00 00 00"),
     dict(port=0, power=75, mode=7, regulation=1, turn=0, run_state=0x20, tacho_limit=0)),
    (lambda: lcp.set_input_mode(0, lcp.TYPE_SWITCH, lcp.MODE_BOOLEAN), H("80 05 00 01 20"),
     dict(port=0, sensor_type=1, sensor_mode=0x20)),
    (lambda: lcp.set_input_mode(2, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW, reply=True), H("00 05 02 0b 00"),
     dict(port=2, sensor_type=0x0B, sensor_mode=0)),
    (lambda: lcp.get_output_state(2), H("00 06 02"), dict(port=2)),
    (lambda: lcp.get_input_values(3), H("00 07 03"), dict(port=3)),
    (lambda: lcp.reset_motor_position(1, True), H("80 0a 01 01"), dict(port=1, relative=True)),
    (lambda: lcp.reset_motor_position(0, False, reply=True), H("00 0a 00 00"), dict(port=0, relative=False)),
    (lambda: lcp.get_battery_level(), H("00 0b"), {}),
    (lambda: lcp.keep_alive(), H("00 0d"), {}),
    (lambda: lcp.keep_alive(reply=False), H("80 0d"), {}),
    (lambda: lcp.ls_get_status(1), H("00 0e 01"), dict(port=1)),
    (lambda: lcp.ls_write(1, b"\x02\x44", 2), H("80 0f 01 02 02 02 44"),
     dict(port=1, tx_len=2, rx_len=2, tx=b"\x02\x44")),
    (lambda: lcp.ls_write(2, b"\x02\x42", 6, reply=True), H("00 0f 02 02 06 02 42"),
     dict(port=2, tx_len=2, rx_len=6, tx=b"\x02\x42")),
    (lambda: lcp.ls_read(2), H("00 10 02"), dict(port=2)),
]

REPLIES = [
    (lcp.SETOUTPUTSTATE, H("02 04 00"), {}),
    (lcp.SETINPUTMODE, H("02 05 00"), {}),
    (lcp.GETOUTPUTSTATE, H("02 06 00 01 9c 07 01 fb 20 01 02 03 04 10 00 00 00 f0 ff ff ff 68 01 00 00"),
     dict(port=1, power=-100, mode=7, regulation=1, turn=-5, run_state=0x20, tacho_limit=0x04030201,
          tacho_count=16, block_tacho_count=-16, rotation_count=360)),
    (lcp.GETINPUTVALUES, H("02 07 00 00 01 00 01 00 ff 03 ff 03 ff 03 ff 03"),
     dict(port=0, valid=True, calibrated=False, sensor_type=1, sensor_mode=0, raw=1023, normalized=1023,
          scaled=1023, calibrated_value=1023)),
    (lcp.RESETMOTORPOSITION, H("02 0a 00"), {}),
    (lcp.GETBATTERYLEVEL, H("02 0b 00 a4 1f"), dict(millivolts=8100)),
    (lcp.KEEPALIVE, H("02 0d 00 c0 27 09 00"), dict(sleep_limit_ms=600000)),
    (lcp.LSGETSTATUS, H("02 0e 00 02"), dict(bytes_ready=2)),
    (lcp.LSWRITE, H("02 0f 00"), {}),
    (lcp.LSREAD, H("02 10 00 02 b2 00") + bytes(14), dict(bytes_read=2, data=b"\xb2\x00", padding=bytes(14))),
]


@pytest.mark.parametrize("build,expected,fields", REQUESTS)
def test_request_golden(build, expected, fields):
    telegram = build()
    assert telegram == expected
    req = lcp.decode_request(telegram)
    assert req.opcode == expected[1] and req.reply == (expected[0] == 0x00)
    assert req.fields == fields


@pytest.mark.parametrize("opcode,expected,fields", REPLIES)
def test_reply_golden(opcode, expected, fields):
    assert len(expected) == lcp.REPLY_LENGTH[opcode]
    reply = lcp.decode_reply(expected, opcode)
    assert reply.status == 0 and reply.fields == fields
    assert lcp.encode_reply(opcode, **fields) == expected


def test_reply_lengths_match_protocol_table():
    assert lcp.REPLY_LENGTH[lcp.GETOUTPUTSTATE] == 25
    assert lcp.REPLY_LENGTH[lcp.GETINPUTVALUES] == 16
    assert lcp.REPLY_LENGTH[lcp.LSREAD] == 20
    assert lcp.REPLY_LENGTH[lcp.KEEPALIVE] == 7
    assert lcp.REPLY_LENGTH[lcp.GETBATTERYLEVEL] == 5
    assert len(lcp.set_output_state(0, 0)) == 12


def test_framing_and_deframer_short_reads():
    t = H("02 0b 00 a4 1f")
    framed = lcp.frame(t)
    assert framed == H("05 00 02 0b 00 a4 1f")
    d = lcp.Deframer()
    stream = framed + lcp.frame(H("02 0d 00 c0 27 09 00"))
    out = []
    for b in stream:  # one byte at a time
        out += d.feed(bytes([b]))
    assert out == [t, H("02 0d 00 c0 27 09 00")]
    assert d.needed() == 2


def test_frame_limits():
    with pytest.raises(lcp.ProtocolError):
        lcp.frame(b"")
    with pytest.raises(lcp.ProtocolError):
        lcp.frame(bytes(65))
    lcp.frame(bytes(64))
    d = lcp.Deframer()
    with pytest.raises(lcp.ProtocolError, match="out of range"):
        d.feed(H("41 00"))  # 65 bytes announced
    with pytest.raises(lcp.ProtocolError):
        lcp.Deframer().feed(H("00 00"))


def test_status_bytes_are_typed_errors():
    assert len(lcp.STATUS_ERRORS) == 16
    with pytest.raises(lcp.IllegalValueError) as e:
        lcp.decode_reply(H("02 07 c0") + bytes(13), lcp.GETINPUTVALUES)  # bad port, zero-filled payload
    assert e.value.status == 0xC0 and "GETINPUTVALUES" in str(e.value)
    with pytest.raises(lcp.UnknownOpcodeError):
        lcp.decode_reply(H("02 0b be"), lcp.GETBATTERYLEVEL)
    with pytest.raises(lcp.PendingError):
        lcp.decode_reply(H("02 10 20") + bytes(17), lcp.LSREAD)
    with pytest.raises(lcp.ChannelNotReadyError):
        lcp.decode_reply(H("02 0e e0 00"), lcp.LSGETSTATUS)
    with pytest.raises(lcp.BusError):
        lcp.decode_reply(H("02 10 dd") + bytes(17), lcp.LSREAD)
    for status, cls in lcp.STATUS_ERRORS.items():
        with pytest.raises(cls):
            lcp.decode_reply(bytes([2, lcp.KEEPALIVE, status]), lcp.KEEPALIVE)


@pytest.mark.parametrize(
    "telegram,opcode,match",
    [
        (H("02 0b 00 a4"), lcp.GETBATTERYLEVEL, "truncated"),
        (H("02 0b 00 a4 1f 00"), lcp.GETBATTERYLEVEL, "oversized"),
        (H("02 0b"), lcp.GETBATTERYLEVEL, "truncated"),
        (H("02 0d 00 c0 27 09 00"), lcp.GETBATTERYLEVEL, "KEEPALIVE received while waiting"),
        (H("03 0b 00 a4 1f"), lcp.GETBATTERYLEVEL, "type byte"),
        (H("02 0b 77 a4 1f"), lcp.GETBATTERYLEVEL, "unknown status"),
        (H("02 07 c0 00 00"), lcp.GETINPUTVALUES, "error reply has 5 bytes"),
        (H("02 10 00 11") + bytes(16), lcp.LSREAD, "claims 17 bytes"),
        (H("02 55 00"), 0x55, "no reply layout"),
    ],
)
def test_strict_reply_decoding(telegram, opcode, match):
    with pytest.raises(lcp.ProtocolError, match=match):
        lcp.decode_reply(telegram, opcode)


def test_strict_request_decoding():
    with pytest.raises(lcp.UnknownOpcodeError):
        lcp.decode_request(H("00 55"))
    with pytest.raises(lcp.ProtocolError, match="expected 3"):
        lcp.decode_request(H("00 06"))
    with pytest.raises(lcp.ProtocolError, match="data bytes"):
        lcp.decode_request(H("80 0f 01 03 02 02 44"))
    with pytest.raises(lcp.ProtocolError, match="not a direct or system command"):
        lcp.decode_request(H("02 9b"))
    with pytest.raises(lcp.UnknownOpcodeError):  # a system command the brick does not emulate
        lcp.decode_request(H("01 99"))
    with pytest.raises(lcp.UnknownOpcodeError):  # a system opcode sent as a direct command
        lcp.decode_request(H("00 9b"))
    assert lcp.decode_request(H("01 9b")) == lcp.Request(lcp.GET_DEVICE_INFO, True, {})
    assert lcp.decode_request(H("81 88")) == lcp.Request(lcp.GET_FIRMWARE_VERSION, False, {})
    with pytest.raises(lcp.ProtocolError, match="too short"):
        lcp.decode_request(H("00"))


def test_encoder_rejects_bad_values():
    with pytest.raises(ValueError, match="power"):
        lcp.set_output_state(0, 101)
    with pytest.raises(ValueError, match="tx_len"):
        lcp.ls_write(0, bytes(17), 1)
    with pytest.raises(ValueError, match="rx_len"):
        lcp.ls_write(0, b"\x02\x42", 17)
    with pytest.raises(ValueError, match="unknown opcode"):
        lcp.encode_request(0x55)


def test_system_commands_connect_info():
    """GET FIRMWARE VERSION / GET DEVICE INFO (LEGO Bluetooth Developer Kit): 7- and 33-byte replies."""
    assert lcp.get_firmware_version() == H("01 88") and lcp.get_device_info() == H("01 9b")
    r = lcp.decode_reply(H("02 88 00 7c 01 1f 01"), lcp.GET_FIRMWARE_VERSION)
    assert (r.protocol_major, r.protocol_minor, r.firmware_major, r.firmware_minor) == (1, 124, 1, 31)
    info = b"\x02\x9b\x00" + b"NXT".ljust(15, b"\0") + bytes.fromhex("00165300000100") + bytes(4) + \
        (110000).to_bytes(4, "little")
    assert len(info) == 33
    r = lcp.decode_reply(info, lcp.GET_DEVICE_INFO)
    assert r.name.rstrip(b"\0") == b"NXT" and r.bt_address[:6] == bytes.fromhex("001653000001")
    assert r.free_flash == 110000
    with pytest.raises(lcp.ProtocolError, match="truncated"):
        lcp.decode_reply(info[:-1], lcp.GET_DEVICE_INFO)
