"""The emulated brick answers like the stock firmware, and its server carries framed bytes (docs/nxt.md)."""

import os
import signal
import socket
import time

import pytest
import serial

from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.emulator import BrickServer, EmulatedBrick, Faults, _command
from curiotorch.envs.nxt.link import Link


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def brick():
    clock = Clock()
    b = EmulatedBrick(clock=clock)
    b.clock_obj = clock
    return b


def test_no_reply_bit_and_unknown_opcode(brick):
    assert brick.handle(lcp.set_output_state(0, 50)) is None
    assert brick.handle(lcp.set_output_state(0, 50, reply=True)) == bytes.fromhex("02 04 00")
    assert brick.handle(bytes.fromhex("00 55")) == bytes.fromhex("02 55 be")
    assert brick.handle(bytes.fromhex("80 55")) is None
    assert brick.handle(bytes.fromhex("00 06")) == bytes.fromhex("02 06 bf") + bytes(22)  # bad packet


def test_bad_port_zero_filled(brick):
    r = brick.handle(lcp.get_input_values(7))
    assert r == bytes.fromhex("02 07 c0") + bytes(13)
    with pytest.raises(lcp.IllegalValueError):
        lcp.decode_reply(r, lcp.GETINPUTVALUES)
    assert brick.handle(lcp.get_output_state(3)) == bytes.fromhex("02 06 c0") + bytes(22)


def test_motor_integrates_tacho_and_honours_limit(brick):
    brick.handle(lcp.set_output_state(0, 50))
    brick.clock_obj.t += 0.1
    r = lcp.decode_reply(brick.handle(lcp.get_output_state(0)), lcp.GETOUTPUTSTATE)
    assert r.tacho_count == 50  # 50 % of 1000 deg/s for 0.1 s
    assert r.power == 50 and r.run_state == lcp.RUN_RUNNING
    brick.handle(lcp.set_output_state(0, -100, tacho_limit=20))
    brick.clock_obj.t += 1.0
    r = lcp.decode_reply(brick.handle(lcp.get_output_state(0)), lcp.GETOUTPUTSTATE)
    assert r.tacho_count == 30 and r.run_state == lcp.RUN_IDLE
    brick.handle(lcp.reset_motor_position(0, relative=True))
    r = lcp.decode_reply(brick.handle(lcp.get_output_state(0)), lcp.GETOUTPUTSTATE)
    assert r.block_tacho_count == 0 and r.tacho_count == 30 and r.rotation_count == 30
    brick.unplug_motor(0)
    brick.handle(lcp.set_output_state(0, 100))
    brick.clock_obj.t += 1.0
    r = lcp.decode_reply(brick.handle(lcp.get_output_state(0)), lcp.GETOUTPUTSTATE)
    assert r.tacho_count == 30  # no motor on the port: the encoder does not move


def test_input_valid_delay_and_touch(brick):
    brick.handle(lcp.set_input_mode(0, lcp.TYPE_SWITCH, lcp.MODE_BOOLEAN))
    r = lcp.decode_reply(brick.handle(lcp.get_input_values(0)), lcp.GETINPUTVALUES)
    assert not r.valid
    brick.clock_obj.t += 0.05
    brick.inputs[0].device.pressed = True
    brick.advance = lambda now: None  # keep the world from moving the arm
    r = lcp.decode_reply(brick.handle(lcp.get_input_values(0)), lcp.GETINPUTVALUES)
    assert r.valid and r.scaled == 1 and r.raw < 512 and r.sensor_type == lcp.TYPE_SWITCH


def test_lowspeed_sequence(brick):
    # LS on a port that is not lowspeed: channel not ready
    r = brick.handle(lcp.ls_write(1, b"\x02\x42", 2, reply=True))
    assert r == bytes.fromhex("02 0f e0")
    brick.handle(lcp.set_input_mode(1, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
    brick.handle(lcp.ls_write(1, b"\x02\x08", 16))
    with pytest.raises(lcp.PendingError):
        lcp.decode_reply(brick.handle(lcp.ls_read(1)), lcp.LSREAD)
    brick.clock_obj.t += 0.01
    st = lcp.decode_reply(brick.handle(lcp.ls_get_status(1)), lcp.LSGETSTATUS)
    assert st.bytes_ready == 16
    r = lcp.decode_reply(brick.handle(lcp.ls_read(1)), lcp.LSREAD)
    assert r.data == b"HiTechncCompass "
    # heading: one 2-byte read
    brick.inputs[1].device.heading = 0
    brick.motors[0].tacho = 3 * 271  # turntable ratio 1/3 -> 271 degrees
    brick.handle(lcp.ls_write(1, b"\x02\x42", 4))
    brick.clock_obj.t += 0.01
    d = lcp.decode_reply(brick.handle(lcp.ls_read(1)), lcp.LSREAD).data
    assert 2 * d[0] + d[1] == 271 and d[2] | d[3] << 8 == 271
    # empty lowspeed port: bus error
    brick.handle(lcp.set_input_mode(3, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
    brick.handle(lcp.ls_write(3, b"\x02\x08", 16))
    brick.clock_obj.t += 0.01
    with pytest.raises(lcp.BusError):
        lcp.decode_reply(brick.handle(lcp.ls_read(3)), lcp.LSREAD)


def test_accelerometer_registers(brick):
    brick.handle(lcp.set_input_mode(2, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
    brick.advance = lambda now: None
    brick.inputs[2].device.counts = (90, -3, 200)
    brick.handle(lcp.ls_write(2, b"\x02\x42", 6))
    brick.clock_obj.t += 0.01
    d = lcp.decode_reply(brick.handle(lcp.ls_read(2)), lcp.LSREAD).data
    hi = [b - 256 if b > 127 else b for b in d[:3]]
    assert [h * 4 + (lo & 3) for h, lo in zip(hi, d[3:], strict=True)] == [90, -3, 200]
    assert hi == [22, -1, 50]


def test_plug_unplug_and_cli_commands(brick):
    assert _command(brick, "unplug S2") == "ok" and brick.inputs[1].device is None
    assert _command(brick, "plug S4 ultrasonic") == "ok" and brick.inputs[3].device.kind == "ultrasonic"
    assert _command(brick, "unplug-motor B") == "ok" and not brick.motors[1].plugged
    assert _command(brick, "plug S1 laser").startswith("error")
    assert _command(brick, "dance").startswith("commands")


def _roundtrip(url: str, telegram: bytes) -> bytes:
    ser = serial.serial_for_url(url, timeout=1.0)
    try:
        ser.write(lcp.frame(telegram))
        head = ser.read(2)
        return ser.read(head[0] | head[1] << 8)
    finally:
        ser.close()


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_server_transports(transport):
    with BrickServer(transport=transport, latency_s=0.01) as srv:
        t = time.perf_counter()
        r = _roundtrip(srv.url, lcp.get_battery_level())
        assert time.perf_counter() - t >= 0.01
        assert lcp.decode_reply(r, lcp.GETBATTERYLEVEL).millivolts == 8100
        if transport == "pty":
            assert os.path.exists(srv.url) and srv.url.startswith("/dev/")
        else:
            assert srv.url.startswith("socket://127.0.0.1:")


def test_server_scripted_faults():
    faults = Faults(script={1: "drop", 2: "corrupt", 4: "disconnect"}, corrupt_header=True)
    with BrickServer(transport="tcp", latency_s=0.0, faults=faults) as srv:
        host, port = srv.url[len("socket://"):].split(":")
        s = socket.create_connection((host, int(port)), timeout=0.3)
        s.sendall(lcp.frame(lcp.keep_alive()))
        with pytest.raises(socket.timeout):
            s.recv(64)  # dropped
        s.sendall(lcp.frame(lcp.keep_alive()))
        bad = s.recv(64)
        assert bad != lcp.frame(lcp.encode_reply(lcp.KEEPALIVE, sleep_limit_ms=600000))
        s.sendall(lcp.frame(lcp.keep_alive()))
        assert s.recv(64) == lcp.frame(lcp.encode_reply(lcp.KEEPALIVE, sleep_limit_ms=600000))
        s.sendall(lcp.frame(lcp.keep_alive()))
        assert s.recv(64) == b""  # disconnected
        s.close()
        assert srv.injected == {"drop": 1, "corrupt": 1, "stall": 0, "disconnect": 1}


def test_faults_reject_unknown_kind():
    with pytest.raises(ValueError, match="unknown fault"):
        Faults(rates={"explode": 0.1})


def test_emulator_runs_standalone_and_prints_its_port():
    import subprocess
    import sys

    from curiotorch.envs.nxt.link import Link

    env = dict(os.environ, PYTHONPATH=os.getcwd())
    # Ctrl-C as from a terminal: a test run started in the background (nohup, &) has SIGINT ignored, and a
    # child would inherit that
    proc = subprocess.Popen([sys.executable, "-m", "curiotorch.envs.nxt.emulator", "--transport", "tcp",
                             "--latency-ms", "1"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=env, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stdout.readline()
        assert "env.port=socket://127.0.0.1:" in line and "use port=" not in line
        url = line.split("env.port=")[1].split()[0]
        from curiotorch.config import compose

        assert compose(["env=nxt", f"env.port={url}"]).env.port == url  # the printed spelling is accepted
        proc.stdout.readline()  # help line
        link = Link(url, timeout_s=0.5).open()
        assert link.request(lcp.get_battery_level()).millivolts == 8100
        proc.stdin.write("unplug S2\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "ok"
        link.send(lcp.set_input_mode(1, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW))
        link.send(lcp.ls_write(1, b"\x02\x08", 16))
        deadline = time.monotonic() + 5.0  # a loaded machine may still find the transaction pending
        while True:
            time.sleep(0.02)
            try:
                link.request(lcp.ls_read(1))
            except lcp.PendingError:
                assert time.monotonic() < deadline, "the I2C transaction never completed"
                continue
            except lcp.BusError:
                break  # no device acknowledged: the unplugged sensor
            pytest.fail("an unplugged digital sensor must give a bus error")
        link.close()
        proc.stdin.close()  # stdin not a terminal: it keeps serving after end of input
        time.sleep(0.1)
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)  # Ctrl-C stops it cleanly
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_oversized_ls_transaction_gets_illegal_size_and_the_brick_keeps_serving():
    """LSWRITE with rx_len > 16 used to kill the serving thread at the next LSREAD (ValueError)."""
    with BrickServer(transport="pty", latency_s=0) as srv, Link(srv.url, timeout_s=0.3) as link:
        link.request(lcp.set_input_mode(1, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW, reply=True))
        with pytest.raises(lcp.IllegalSizeError):
            link.request(bytes([0x00, lcp.LSWRITE, 1, 2, 20, lcp.I2C_ADDRESS, 0x42]))
        with pytest.raises(lcp.IllegalSizeError):  # tx_len 17
            link.request(bytes([0x00, lcp.LSWRITE, 1, 17, 1]) + bytes(17))
        assert link.request(lcp.ls_read(1)).bytes_read == 0
        assert link.request(lcp.keep_alive()).sleep_limit_ms == 600_000  # still serving
        assert srv.brick.internal_errors == 0 and srv.errors == 0


def test_system_commands_clients_send_on_connect():
    brick = EmulatedBrick()
    fw = lcp.decode_reply(brick.handle(lcp.get_firmware_version()), lcp.GET_FIRMWARE_VERSION)
    assert (fw.firmware_major, fw.firmware_minor, fw.protocol_major, fw.protocol_minor) == (1, 31, 1, 124)
    info = lcp.decode_reply(brick.handle(lcp.get_device_info()), lcp.GET_DEVICE_INFO)
    assert info.name.rstrip(b"\0") == b"NXT" and len(info.bt_address) == 7
    assert brick.handle(bytes([0x01, 0x99])) == bytes([0x02, 0x99, 0xBE])  # other system commands: 0xBE
    assert brick.handle(bytes([0x81, 0x88])) is None  # no-reply bit


def test_a_failing_world_answers_request_failed():
    class Broken(EmulatedBrick):
        def advance(self, now):
            raise RuntimeError("boom")

    brick = Broken()
    assert brick.handle(lcp.get_output_state(0))[:3] == bytes([0x02, lcp.GETOUTPUTSTATE, 0xBD])
    assert brick.internal_errors == 1
