"""The resource manager: framing on short reads, time-outs, stale replies, keep-alive, reconnect."""

import contextlib
import time

import pytest

from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.emulator import BrickServer, EmulatedBrick, Faults
from curiotorch.envs.nxt.link import Link, LinkDown


class TricklingSerial:
    """A fake port whose reads return at most one byte (worst-case short reads), answering like a brick."""

    def __init__(self, *args, **kwargs) -> None:
        self.brick = EmulatedBrick()
        self.out = bytearray()
        self.deframer = lcp.Deframer()

    def write(self, data: bytes) -> None:
        for t in self.deframer.feed(data):
            r = self.brick.handle(t)
            if r is not None:
                self.out += lcp.frame(r)

    def read(self, n: int) -> bytes:
        if not self.out:
            time.sleep(0.001)
            return b""
        b = bytes(self.out[:1])
        del self.out[:1]
        return b

    def reset_input_buffer(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_short_reads_never_misframe():
    link = Link("fake://", timeout_s=0.5, serial_factory=TricklingSerial).open()
    for _ in range(5):
        assert link.request(lcp.get_battery_level()).millivolts == 8100
        assert link.request(lcp.get_output_state(1)).port == 1
        assert link.request(lcp.keep_alive()).sleep_limit_ms == 600000
    assert link.stats.timeouts == 0 and link.stats.protocol_errors == 0


def test_dropped_reply_is_retried():
    with BrickServer(transport="pty", latency_s=0.001, faults=Faults(script={3: "drop"})) as srv:
        link = Link(srv.url, timeout_s=0.1).open()  # request 1 = the KEEPALIVE check
        assert link.request(lcp.get_battery_level()).millivolts == 8100  # request 2
        t = time.perf_counter()
        assert link.request(lcp.get_output_state(0)).port == 0  # request 3 dropped, retried as 4
        assert time.perf_counter() - t >= 0.1
        assert link.stats.timeouts == 1 and link.stats.retries == 1 and link.up
        link.close()


def test_corrupted_header_is_a_protocol_error_then_retried():
    faults = Faults(script={2: "corrupt"}, corrupt_header=True, seed=3)
    with BrickServer(transport="tcp", latency_s=0.001, faults=faults) as srv:
        link = Link(srv.url, timeout_s=0.1).open()
        assert link.request(lcp.get_input_values(2)).port == 2
        assert link.stats.protocol_errors + link.stats.timeouts == 1 and link.stats.retries == 1
        link.close()


def test_stale_reply_after_stall_is_not_taken():
    faults = Faults(script={2: "stall"}, stall_s=0.15)
    with BrickServer(transport="pty", latency_s=0.001, faults=faults) as srv:
        link = Link(srv.url, timeout_s=0.05, retries=0, max_failures=5).open()
        with pytest.raises(lcp.LCPError):
            link.request(lcp.get_output_state(0))  # stalled past its time-out
        time.sleep(0.2)  # the late reply for port 0 arrives meanwhile
        assert link.request(lcp.get_output_state(1)).port == 1
        link.close()


def test_disconnect_is_resynchronised_within_the_request():
    """A connection closed during a request is reopened at once and the request carried on."""
    with BrickServer(transport="tcp", latency_s=0.001, faults=Faults(script={3: "disconnect"})) as srv:
        link = Link(srv.url, timeout_s=0.1, backoff_s=0.05).open()  # telegram 1 = the KEEPALIVE check
        reconnected = []
        link.on_reconnect.append(lambda: reconnected.append(True))
        link.request(lcp.get_battery_level())
        assert link.request(lcp.get_battery_level()).millivolts == 8100  # 3 closes it; 4 checks, 5 answers
        assert link.up and reconnected == [True] and srv.received == 5
        s = link.stats
        assert s.drops == 1 and s.reconnects == 1 and s.resyncs == 1 and s.retries == 1 and s.replayed == 0
        link.close()


def test_commands_lost_with_the_connection_are_replayed():
    """No-reply commands written since the last reply are sent again after the reconnect, in order: the
    one the brick got before it closed the connection, and the one written into the dead connection."""
    with BrickServer(transport="tcp", latency_s=0.001, faults=Faults(script={3: "disconnect"})) as srv:
        link = Link(srv.url, timeout_s=0.1).open()
        link.request(lcp.get_battery_level())  # 2: confirms everything before it
        link.send(lcp.set_output_state(0, 30, lcp.MOTORON, lcp.REG_IDLE, 0, lcp.RUN_RUNNING, 0))  # 3: closes
        time.sleep(0.02)  # the brick has closed the connection
        with contextlib.suppress(LinkDown):  # written into the dead socket (or found broken: resynchronised)
            link.send(lcp.set_output_state(1, -40, lcp.MOTORON, lcp.REG_IDLE, 0, lcp.RUN_RUNNING, 0))
        assert link.request(lcp.get_output_state(1)).power == -40
        assert srv.brick.motors[0].power == 30 and link.up
        replayed = link.stats.replayed
        assert link.stats.resyncs == 1 and replayed in (1, 2)  # 1: the second send found the socket broken
        assert link.request(lcp.get_output_state(0)).power == 30
        assert link.stats.replayed == replayed  # a reply came: nothing left to replay
        link.close()


def test_a_down_link_reconnects_when_due():
    """A connection that cannot be reopened at once: LinkDown, then reconnect_if_due once it is back."""
    faults = Faults(script={3: "disconnect", 4: "disconnect"})  # the request, then the reconnect's check
    with BrickServer(transport="tcp", latency_s=0.001, faults=faults) as srv:
        link = Link(srv.url, timeout_s=0.1, backoff_s=0.05).open()
        link.request(lcp.get_battery_level())
        with pytest.raises(LinkDown):
            link.request(lcp.get_battery_level())
        assert not link.up and 0.0 < link.seconds_until_retry() <= 0.05
        with pytest.raises(LinkDown):
            link.send(lcp.keep_alive(reply=False))
        time.sleep(link.seconds_until_retry())
        assert link.reconnect_if_due() and link.up
        assert link.request(lcp.get_battery_level()).millivolts == 8100
        assert link.stats.reconnects == 1 and link.stats.drops == 1 and link.stats.resyncs == 0
        link.close()


def test_backoff_grows_while_brick_is_gone():
    srv = BrickServer(transport="tcp", latency_s=0.001).start()
    link = Link(srv.url, timeout_s=0.05, backoff_s=0.02, backoff_max_s=0.08).open()
    srv.close()
    with pytest.raises(LinkDown):
        for _ in range(3):
            link.request(lcp.get_battery_level())
    waits = []
    for _ in range(4):
        time.sleep(link.seconds_until_retry())
        assert not link.reconnect_if_due()
        waits.append(link.seconds_until_retry())
    assert waits[0] < waits[-1] <= 0.08 + 1e-6


def test_keepalive_is_sent_without_reply():
    with BrickServer(transport="pty", latency_s=0.0) as srv:
        link = Link(srv.url, timeout_s=0.1, keepalive_s=0.0).open()
        for _ in range(3):
            link.request(lcp.get_battery_level())
        time.sleep(0.02)
        assert srv.brick.counts[lcp.KEEPALIVE] >= 4  # the open check + one before each request
        assert link.stats.round_trips == 4
        link.close()


def test_open_failure_is_clear():
    from curiotorch.envs.nxt.link import BrickNotFound, LinkDown, LinkError

    with pytest.raises(BrickNotFound, match="/dev/nonexistent-nxt") as e:
        Link("/dev/nonexistent-nxt", timeout_s=0.05).open()
    assert "\n" not in str(e.value) and isinstance(e.value, LinkError)
    assert isinstance(e.value, ConnectionError)
    assert issubclass(LinkDown, LinkError)
    with BrickServer(transport="tcp", latency_s=0.0) as srv:  # a port that answers nothing
        srv.brick.handle = lambda telegram: None
        with pytest.raises(BrickNotFound, match=r"no complete reply"):
            Link(srv.url, timeout_s=0.05).open()


def test_a_flapping_link_backs_off_instead_of_storming():
    """A link that drops again right after each reconnect keeps doubling its back-off."""
    faults = Faults(rates={"disconnect": 1.0})  # every telegram after the reconnect check drops it
    with BrickServer(transport="tcp", latency_s=0.0) as srv:
        link = Link(srv.url, timeout_s=0.1, backoff_s=0.01, backoff_max_s=0.08).open()
        srv.faults = faults
        waits = []
        for _ in range(5):
            received = srv.received
            with pytest.raises(LinkDown):
                link.request(lcp.get_battery_level())
            waits.append(link.seconds_until_retry())
            if not waits[1:]:  # the first drop of a working link: reconnected at once (its check dropped too)
                assert srv.received == received + 2
            else:  # dropped again before 3 requests succeeded: no immediate reconnect
                assert srv.received == received + 1
            time.sleep(waits[-1] + 0.002)
            srv.faults = Faults()
            assert link.reconnect_if_due()
            srv.faults = faults
        assert 0.005 < waits[0] < waits[1] < waits[2] < waits[3] <= 0.08 + 1e-3  # 0.01, 0.02, 0.04, capped
        assert link.stats.resyncs == 0
        link.close()


def test_send_and_request_check_the_reply_bit():
    link = Link("fake://", serial_factory=TricklingSerial).open()
    with pytest.raises(ValueError):
        link.send(lcp.get_battery_level())
    with pytest.raises(ValueError):
        link.request(lcp.keep_alive(reply=False))
