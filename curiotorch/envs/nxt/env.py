"""The real NXT as a TorchRL environment (paper §2.1, §4.1; contract: docs/interfaces.md).

``make_env("nxt", port="/dev/rfcomm0")`` opens the brick through the resource manager (:mod:`link`), lets
the device manager (:mod:`devices`) identify what is plugged in, and steps it: each step sends the chosen
motor command (no reply) and reads every device once. Labels take fixed-capacity slots (``slots``, default
16 from the port map) in order of appearance; actions take M = 3 slots per output port (9): forward,
backward, stop, assigned to motors in order of appearance (the paper's A1-A3 for the turntable, A4-A6 for
the arm). Device changes come from detection; ``attach``/``detach`` only declare analog sensors whose port
map entry says ``detect: operator`` (an analog sensor cannot be detected electrically).

**Pacing** (paper §4.1): steps start ``control_period`` seconds apart (default: the simulated arm's
control period from ``envs/arm/catalogue.yaml``, 0.7 s), so one step on the brick moves the motors as
much as one step of the MuJoCo arm; ``control_period=0`` runs as fast as the link allows. A step that
finds the time already past starts at once and the schedule restarts from it (no burst of catch-up steps).

**Extensions of the contract**: extra observation keys ``link_up`` (bool ``[B]``) and ``step_time``
(float32 ``[B]``: seconds since the previous step's motor command, as measured; the period itself is
``env.control_period``). A link that drops during a step is reconnected within the step's time (its
control period, or ``down_step_s`` when unpaced; at most ``step_attempts`` tries) and the step is
retried, so a short drop loses no step. A step the link stays down for is not faked: it returns
``present`` all False, ``sensation`` and ``raw`` all 0, the last known ``action_mask`` (so the agent can
still pick an action; it is *not* delivered) and ``link_up`` False. After a reconnect the device manager
resumes (:meth:`DeviceManager.resume`); the agent's state lives outside the env and is never touched.

**Closing** (:meth:`close`, leaving a ``with`` block, interpreter exit) stops the motors for certain: the
stop (brake, then float) is sent with replies and every port's state read back, and on any failure the
link is reconnected and the stop sent again, until the brick confirms or ``stop_timeout_s`` (10 s) has
passed (at least twice). If it never confirms, :meth:`close` raises :class:`MotorsNotStopped` (the motors
may still be running; ``python -m curiotorch.train`` then exits with status 2, its outputs written). A step
that raises (Ctrl-C included) sends the stop at once without waiting; closing then confirms it.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import logging
import math
import time
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch
import yaml
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Unbounded

from curiotorch.envs.base import ReconfigurableEnv
from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.devices import CONFIRM_READS, DeviceManager, Poll
from curiotorch.envs.nxt.link import PORT_ERRORS, Link, LinkDown, LinkError, MotorsNotStopped
from curiotorch.envs.specs import NO_ACTION
from curiotorch.resources import data_dir
from curiotorch.sensation import Normaliser

log = logging.getLogger(__name__)

PORT_HELP = ("pass the brick's serial port, e.g. port=/dev/rfcomm0 (env.port=/dev/rfcomm0 on the command "
             "line; Linux, after `rfcomm bind`), COM5 (Windows), /dev/tty.NXT-DevB-1 (macOS) or "
             "socket://host:port; without hardware run `python -m curiotorch.envs.nxt.emulator` and pass "
             "the env.port=... it prints")


def arm_control_period() -> float:
    """The simulated arm's control period (``physics.control_period`` of ``envs/arm/catalogue.yaml``)."""
    with open(data_dir("envs") / "arm" / "catalogue.yaml") as f:
        return float((yaml.safe_load(f) or {}).get("physics", {}).get("control_period", 0.7))


def _close_at_exit(ref: weakref.ref) -> None:
    env = ref()
    if env is not None:
        try:
            env.close(raise_if_closed=False)
        except MotorsNotStopped as e:  # nobody left to raise it to: say it as loudly as logging can
            log.critical("%s", e)


class NXTEnv(ReconfigurableEnv):
    """A LEGO NXT brick on the stock firmware as an ``EnvBase`` with batch size [1] (see module docstring)."""

    def __init__(
        self,
        port: str | None = None,
        port_map: str | Path | dict = "paper_robot",
        catalogue: str | Path | dict = "devices",
        batch_size: int | Sequence[int] = 1,
        slots: int | None = None,
        timeout_s: float = 0.5,
        retries: int = 1,
        max_failures: int = 2,
        backoff_s: float = 0.1,
        backoff_max_s: float = 5.0,
        keepalive_s: float = 60.0,
        down_step_s: float = 0.1,
        open_timeout_s: float = 10.0,
        control_period: float | None = None,
        realtime: bool = True,
        step_attempts: int = 4,
        stop_timeout_s: float = 10.0,
        confirm_reads: int = CONFIRM_READS,
        clock: Callable[[], float] | None = None,
        link: Link | None = None,
        device: str | torch.device = "cpu",
        seed: int | None = None,
    ) -> None:
        b = [batch_size] if isinstance(batch_size, int) else list(batch_size)
        if b != [1]:
            raise ValueError(f"the NXT env drives one brick: batch_size must be 1, not {batch_size}")
        if link is None:
            if not port:
                raise ValueError(f"no port given: {PORT_HELP}")
            link = Link(str(port), timeout_s=timeout_s, retries=retries, max_failures=max_failures,
                        backoff_s=backoff_s, backoff_max_s=backoff_max_s, keepalive_s=keepalive_s)
        period = arm_control_period() if control_period is None else float(control_period)
        if not math.isfinite(period) or period < 0:
            raise ValueError(f"control_period={control_period!r}: expected seconds >= 0 (0 = unpaced)")
        if int(step_attempts) < 1:
            raise ValueError(f"step_attempts={step_attempts!r}: expected an integer >= 1")
        if not math.isfinite(float(stop_timeout_s)) or float(stop_timeout_s) < 0:
            raise ValueError(f"stop_timeout_s={stop_timeout_s!r}: expected seconds >= 0")
        devices = DeviceManager(link, port_map, catalogue, confirm_reads=confirm_reads,
                                clock=clock or time.monotonic)
        capacity = int(slots if slots is not None else devices.port_map.get("slots", 16))
        if capacity < 1:
            raise ValueError(f"slots must be >= 1, not {capacity}")
        reserved = list(devices.port_map.get("reserve_slots") or [])
        if len(set(reserved)) != len(reserved) or len(reserved) > capacity:
            raise ValueError(f"reserve_slots must be unique labels, at most slots={capacity}: {reserved}")
        super().__init__(
            slots=capacity, actions=devices.action_capacity, batch_size=1, reserve=reserved, device=device,
            observations={"link_up": Binary(n=1, shape=(1,), dtype=torch.bool),
                          "step_time": Unbounded(shape=(1,), dtype=torch.float32)},
        )
        self.link = link
        self.down_step_s = down_step_s
        self.control_period = period
        self.realtime = bool(realtime)
        self.step_attempts = int(step_attempts)
        self.stop_timeout_s = float(stop_timeout_s)
        self._next_step_at: float | None = None
        self._last_step_at: float | None = None
        self._step_time = 0.0
        self._closed_hw = False
        self.devices = devices
        self.n_slots, self.n_actions = self.C, self.M
        self.normaliser = Normaliser(self.devices.label_ranges)
        self.link_up = False
        if seed is not None:
            self.set_seed(seed)
        if not link.up:
            link.open()
        try:
            self._initialise(open_timeout_s)
        except BaseException:
            try:
                self._shutdown()
            except MotorsNotStopped as e:  # the original error is raised; this one must not go unsaid
                log.error("%s", e)
            raise
        self._atexit = functools.partial(_close_at_exit, weakref.ref(self))
        atexit.register(self._atexit)

    def _initialise(self, timeout_s: float) -> None:
        """Initialise the brick; if the link drops meanwhile, reconnect and initialise again until
        ``timeout_s``, so that the env never starts without knowing its devices."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.devices.initialise()
                break
            except LinkDown:
                log.warning("NXT link dropped while initialising; reconnecting")
            while not self.link.up:
                if time.monotonic() > deadline:
                    raise LinkError(f"NXT on {self.link.url!r}: could not initialise the brick within "
                                    f"{timeout_s} s (link keeps dropping)") from None
                time.sleep(max(0.005, self.link.seconds_until_retry()))
                with contextlib.suppress(LinkDown):
                    self.link.reconnect_if_due()
        self.link_up = True
        self._mask = torch.tensor([self.devices.available_actions()], dtype=torch.bool)  # known from now on

    # ---- contract attributes
    @property
    def label_ranges(self) -> dict[str, tuple[float, float]]:
        return dict(self.devices.label_ranges)

    @property
    def configurations(self) -> dict[str, int]:
        """Configuration name -> index, in order of first appearance."""
        return self._config_ids

    def _set_seed(self, seed: int | None) -> None:
        """Nothing to seed: the brick is the world and the env draws no random numbers."""

    # ---- observation
    def _slot(self, label: str) -> int | None:
        """The label's slot (:meth:`ReconfigurableEnv._slot`); a new label's declared range is noted."""
        new = label not in self._slot_of
        i = super()._slot(label)
        if new and i is not None:
            rng = self.devices.label_ranges.get(label)
            if rng is not None and label not in self.normaliser.ranges:
                self.normaliser.declare(label, *rng)
        return i

    def _observation(self, poll: Poll | None, step: bool = True) -> TensorDict:
        C = self.n_slots
        sensation = torch.zeros(1, C)
        raw = torch.zeros(1, C)
        present = torch.zeros(1, C, dtype=torch.bool)
        if poll is not None:
            for label, v in poll.values.items():
                i = self._slot(label)
                if i is not None:
                    raw[0, i] = v
                    sensation[0, i] = self.normaliser.normalise(label, v)
                    present[0, i] = True
            self._mask = torch.tensor([self.devices.available_actions()], dtype=torch.bool)
            name = "+".join(poll.devices) or "none"
            if name != self.configuration_name:
                log.warning("NXT configuration: %s (step %d)", name, self.step_count)
            self.configuration_name = name
        idx = self._configuration_index(self.configuration_name)
        self._spec_mask.copy_(self._mask)
        out = TensorDict(
            {
                "sensation": sensation,
                "present": present,
                "raw": raw,
                "action_mask": self._mask.clone(),
                "configuration": torch.tensor([idx], dtype=torch.int64),
                "link_up": torch.tensor([poll is not None]),
                "step_time": torch.tensor([self._step_time if step else 0.0], dtype=torch.float32),
                "done": torch.zeros(1, 1, dtype=torch.bool),
                "terminated": torch.zeros(1, 1, dtype=torch.bool),
            },
            batch_size=[1],
        )
        if step:
            out.set("reward", torch.zeros(1, 1))
        return out

    def _pace(self) -> float | None:
        """Wait for this step's start time (``control_period`` after the previous step's); return the
        step's end (None when unpaced), until which a dropped link may be reconnected within the step.
        With ``realtime=False`` (a brick with its own clock, e.g. the twin) nothing waits and
        ``step_time`` is the period."""
        now = time.monotonic()
        if not self.realtime:
            self._step_time = self.control_period
            return None
        if self.control_period > 0 and self._next_step_at is not None and now < self._next_step_at:
            time.sleep(self._next_step_at - now)
            now = time.monotonic()
        if self._last_step_at is not None:
            self._step_time = now - self._last_step_at
        self._last_step_at = now
        self._next_step_at = now + self.control_period
        return now + self.control_period if self.control_period > 0 else None

    def _poll_or_down(self, action: int | None, deadline: float | None = None) -> Poll | None:
        """Execute ``action`` and poll. A link that drops is reconnected (back-off permitting) and the
        step retried, at most ``step_attempts`` tries, until ``deadline`` (the step's end when paced) or
        ``down_step_s`` after the drop, whichever is later; None: a link-down step."""
        limit = time.monotonic() + self.down_step_s
        for _ in range(self.step_attempts):
            if not self.link.up:
                wait = self.link.seconds_until_retry()
                if time.monotonic() + wait > max(limit, deadline or 0.0):
                    break
                if wait > 0:
                    time.sleep(wait)
                with contextlib.suppress(LinkDown):
                    self.link.reconnect_if_due()
            if self.link.up:
                try:
                    if action is not None:
                        self.devices.execute(action)
                    poll = self.devices.poll()
                    self.link_up = True
                    return poll
                except LinkDown:
                    limit = time.monotonic() + self.down_step_s
        if self.link_up:
            log.warning("NXT link down at step %d: steps are marked link_up=False until it returns",
                        self.step_count)
        self.link_up = False
        left = max(limit, deadline or 0.0) - time.monotonic()
        time.sleep(max(0.0, min(left, self.link.seconds_until_retry())))
        return None

    # ---- EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        self._check_open()
        self.step_count = 0
        self._next_step_at = self._last_step_at = None
        self._step_time = 0.0
        try:
            poll = self._poll_or_down(None)
        except BaseException:
            self._emergency_stop()
            raise
        return self._observation(poll, step=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_open()
        action: int | None = int(tensordict.get("action").reshape(-1)[0])
        if action == NO_ACTION and not bool(self._mask[0].any()):
            action = None  # no motor plugged in: poll only
        elif not 0 <= action < self.n_actions or not bool(self._mask[0, action]):
            name = self.action_names[action] if 0 <= action < self.n_actions else str(action)
            what = self.devices.action_table()[action] if 0 <= action < self.n_actions else None
            avail = [n for n, ok in zip(self.action_names, self._mask[0].tolist(), strict=True) if ok]
            detail = f" ({what[0]} {what[1]})" if what else ""
            raise ValueError(f"action {name}{detail} is not available now; available: {avail}")
        try:
            poll = self._poll_or_down(action, self._pace())
        except BaseException:
            self._emergency_stop()
            raise
        self.step_count += 1
        return self._observation(poll)

    def observe(self) -> TensorDictBase:
        """Read the robot now without acting or counting a step (e.g. to resume after load_state_dict)."""
        self._check_open()
        return self._observation(self._poll_or_down(None), step=False)

    def _check_open(self) -> None:
        if self._closed_hw:
            raise RuntimeError("the NXT env is closed")

    # ---- strings (sensation_strings, action_strings: ReconfigurableEnv's)
    def action_meanings(self) -> list[str | None]:
        """Per action slot: e.g. ``"motor1 forward"``, or None while the slot is unassigned."""
        return [f"{t[0]} {t[1]}" if t else None for t in self.devices.action_table()]

    # ---- reconfiguration by the operator (analog sensors only)
    def attach(self, module: str) -> None:
        self.devices.attach(module)

    def detach(self, module: str) -> None:
        self.devices.detach(module)

    # ---- state
    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:  # type: ignore[override]
        return {
            "step_count": self.step_count,
            "slot_labels": list(self.slot_labels),
            "configurations": dict(self.configurations),
            "normaliser": self.normaliser.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any], *args: Any, **kwargs: Any) -> None:  # type: ignore[override]
        """Restore slot assignment, configuration indices and step count (the brick itself is re-read)."""
        labels = list(state["slot_labels"])
        if len(labels) != self.n_slots:
            raise ValueError(f"state has {len(labels)} slots, env has {self.n_slots}")
        self.slot_labels = labels
        self._slot_of = {lab: i for i, lab in enumerate(labels) if lab is not None}
        self._config_ids = dict(state["configurations"])
        self.normaliser.load_state_dict(state["normaliser"])
        self.step_count = int(state["step_count"])

    # ---- shutdown
    def _emergency_stop(self) -> None:
        try:
            if self.link.up:
                self.devices.stop_motors(confirm=False)
        except Exception as e:  # the original error matters more
            log.error("NXT: could not stop the motors: %s", e)

    def _stop_confirmed(self) -> MotorsNotStopped | None:
        """Stop the motors until the brick confirms it (:meth:`DeviceManager.stop_motors` with replies and
        read-back), reconnecting a down link, for up to ``stop_timeout_s`` and at least two attempts;
        None when confirmed, else the error to raise."""
        start = time.monotonic()
        deadline = start + self.stop_timeout_s
        attempts = 0
        last: BaseException | None = None
        while attempts < 2 or time.monotonic() < deadline:
            attempts += 1
            try:
                if not self.link.up:
                    time.sleep(min(self.link.seconds_until_retry(), max(0.0, deadline - time.monotonic())))
                    self.link.reconnect_if_due()
                if self.link.up:
                    self.devices.stop_motors(confirm=True)
                    if attempts > 1:
                        log.warning("NXT: the brick confirmed the motors stopped (attempt %d)", attempts)
                    return None
                last = LinkDown(f"{self.link.url}: could not reconnect")
            except (LinkError, lcp.LCPError, *PORT_ERRORS) as e:
                last = e
                log.info("NXT: stopping the motors, attempt %d failed: %s", attempts, e)
            time.sleep(max(0.0, min(0.02, deadline - time.monotonic())))  # no busy loop on a refusing brick
        why = " ".join(str(last).split()) or type(last).__name__
        return MotorsNotStopped(
            f"NXT on {self.link.url!r}: the brick did not confirm that the motors stopped ({attempts} "
            f"attempts in {time.monotonic() - start:.1f} s, stop_timeout_s={self.stop_timeout_s:g}; last: "
            f"{type(last).__name__}: {why}): THE MOTORS MAY STILL BE RUNNING - switch the brick off")

    def _shutdown(self) -> None:
        """Stop the motors (confirmed) and close the link; raises :class:`MotorsNotStopped` (after closing)
        when the brick never confirmed the stop."""
        if self._closed_hw:
            return
        self._closed_hw = True
        error = None
        try:
            error = self._stop_confirmed()
        finally:
            self.link.close()
            fn = getattr(self, "_atexit", None)
            if fn is not None:
                atexit.unregister(fn)
                self._atexit = None
        if error is not None:
            raise error

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Stop the motors (confirmed, see the module docstring) and close the link; raises
        :class:`MotorsNotStopped` when the brick never confirmed the stop (the env is closed all the same)."""
        try:
            self._shutdown()
        finally:
            super().close(raise_if_closed=raise_if_closed)

    def __enter__(self) -> NXTEnv:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close(raise_if_closed=False)


def make_nxt_env(**overrides: Any) -> NXTEnv:
    """``make_env("nxt", port=..., **overrides)``: see :class:`NXTEnv` for every override."""
    return NXTEnv(**overrides)


__all__ = ["MotorsNotStopped", "NXTEnv", "arm_control_period", "make_nxt_env"]
