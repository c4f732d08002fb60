"""Closing the NXT env stops the motors for certain (docs/nxt.md "Closing"): the stop is retried through
faults until the brick confirms it, and a brick that never confirms is an error, also for the training CLI."""

import re
import time

import pytest
import torch

from curiotorch import make_env
from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.emulator import BrickServer, EmulatedBrick, Faults
from curiotorch.envs.nxt.env import MotorsNotStopped
from curiotorch.train import main

FAST = dict(timeout_s=0.05, backoff_s=0.02, backoff_max_s=0.1, down_step_s=0.01, control_period=0)


def running_env(srv, **kw):
    """An env whose motors A and B are running."""
    env = make_env("nxt", port=srv.url, **{**FAST, **kw})
    td = env.reset()
    env.step(td.set("action", torch.tensor([0])))
    env.step(td.set("action", torch.tensor([4])))
    assert srv.brick.motors[0].running() and srv.brick.motors[1].running()
    return env


def stopped(brick) -> bool:
    return all(m.power == 0 and m.run_state == lcp.RUN_IDLE and not m.running() for m in brick.motors)


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_close_confirms_the_stop_through_faults(transport):
    """Every fault kind on the telegrams of the stop itself: the stop is sent again until confirmed."""
    with BrickServer(transport=transport, latency_s=0.0) as srv:
        env = running_env(srv)
        n = srv.received
        kinds = ["drop", "corrupt", "stall", "disconnect", "drop", "corrupt", "disconnect"]
        srv.faults = Faults(script={n + 1 + i: k for i, k in enumerate(kinds)}, corrupt_header=True,
                            stall_s=0.15, disconnect_s=0.1, seed=1)
        env.close()  # no error: confirmed
        assert stopped(srv.brick) and not env.link.up
        assert sum(srv.injected.values()) == len(kinds)  # every scripted fault hit the stop
        with pytest.raises(RuntimeError, match="closed"):
            env.observe()


def test_close_reconnects_a_down_link_to_stop():
    with BrickServer(transport="tcp", latency_s=0.0) as srv:
        env = running_env(srv)
        srv.faults = Faults(rates={"disconnect": 1.0})  # every connection closes at its first telegram
        td = env.step(env.observe().set("action", torch.tensor([0])))["next"]
        assert not bool(td["link_up"]) and not env.link.up
        srv.faults = Faults()  # the brick is back
        env.close()
        assert stopped(srv.brick)


class DeafToStop(EmulatedBrick):
    """A brick that never carries out the stop of every port: silent to it (``answer=False``), or
    acknowledging it while the motors keep running (``answer=True``)."""

    def __init__(self, answer: bool) -> None:
        super().__init__()
        self.answer = answer

    def _execute(self, req, now):
        if req.opcode == lcp.SETOUTPUTSTATE and req.fields["port"] == lcp.OUT_ALL:
            return lcp.encode_reply(req.opcode) if self.answer else None
        return super()._execute(req, now)


@pytest.mark.parametrize("answer,why", [(False, "LinkTimeout|LinkDown"), (True, "port A reports power")])
def test_a_brick_that_never_confirms_the_stop_is_an_error(answer, why):
    with BrickServer(DeafToStop(answer), transport="pty", latency_s=0.0) as srv:
        env = running_env(srv, stop_timeout_s=0.3)
        t = time.perf_counter()
        with pytest.raises(MotorsNotStopped, match="MAY STILL BE RUNNING") as e:
            env.close()
        assert 0.3 <= time.perf_counter() - t < 3.0  # bounded by stop_timeout_s (plus one attempt)
        msg = str(e.value)
        assert srv.url in msg and "\n" not in msg and re.search(why, msg), msg
        assert int(msg.split(" attempts")[0].rsplit("(", 1)[1]) >= 2
        assert srv.brick.motors[0].running() and not env.link.up  # the truth: still running; link closed
        with pytest.raises(RuntimeError, match="closed"):
            env.observe()
        env.close(raise_if_closed=False)  # closed once: nothing raised again


def test_stop_timeout_is_checked():
    with pytest.raises(ValueError, match="stop_timeout_s=-1"):
        make_env("nxt", port="/dev/null", stop_timeout_s=-1)


TINY = ["steps=20", "logging=minimal", "logging.log_every=10", "logging.checkpoint_every=10", "name=r"]


@pytest.mark.parametrize("interrupted", [False, True])
def test_train_fails_when_the_motors_are_not_confirmed_stopped(tmp_path, monkeypatch, capsys, interrupted):
    """``python -m curiotorch.train``: exit status 2 with the error on stderr; outputs and checkpoints kept
    (a run interrupted by Ctrl-C says so too, and still fails with the motors' error)."""
    monkeypatch.chdir(tmp_path)
    if interrupted:
        from curiotorch.envs.nxt.env import NXTEnv

        step = NXTEnv._step

        def ctrl_c_at_15(self, td):
            if self.step_count == 15:
                raise KeyboardInterrupt
            return step(self, td)

        monkeypatch.setattr(NXTEnv, "_step", ctrl_c_at_15)
    with BrickServer(DeafToStop(answer=True), transport="pty", latency_s=0.0) as srv:
        code = main(["env=nxt", f"env.port={srv.url}", "env.control_period=0", "env.timeout_s=0.05",
                     "env.stop_timeout_s=0.2", *TINY])
    captured = capsys.readouterr()
    assert code == 2
    assert "MotorsNotStopped" in captured.err and "MAY STILL BE RUNNING" in captured.err
    run = tmp_path / "runs" / "r"
    assert list((run / "checkpoints").glob("ckpt-*.pt"))
    if interrupted:
        assert "Interrupted at step" in captured.out and not (run / "metrics.json").exists()
    else:
        assert (run / "metrics.json").exists() and "Run folder" in captured.out
