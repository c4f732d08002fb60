"""Collector (docs/interfaces.md): steps an env from ``make_env`` and a curious agent together, learning
online.

TorchRL's style: an iterable of TensorDict batches with ``frames_per_batch`` and ``total_frames`` counted in
robot-steps (frames), so a batch holds ``frames_per_batch // B`` agent steps of all B robots, in the layout
of ``torchrl.collectors.Collector`` for a batched env: batch size ``[B, T]``, S(t) at the root and S(t+1)
with the env's reward and done flags under ``"next"``, the agent's outputs beside the action (``("agent",
...)``, the agent's policy keys), so TorchRL's replay buffers and transforms take a batch as it is. The
agent learns inside ``agent.step`` on every step (paper §2.2: online Q-learning), so there is no replay
buffer and no separate update call.

Unlike ``torchrl.collectors.Collector``, the hot loop works on plain tensors: per step it calls
``agent.step`` (or ``agent.step_into``, which writes into rows allocated once per batch) once and the env's
``_step`` once (:func:`curiotorch.tdcompat.env_outputs`: it skips TorchRL's per-step spec checks and
``step_mdp`` bookkeeping, which is sound because these envs never finish: ``done`` is always False, the
robot is never reset). Per-step rows are kept as references and stacked once per batch. An env with
``_step_shared`` and ``SHARED_OUTPUTS`` (the arm) whose ``_step`` is marked ``calls_step_shared`` (not
overridden) is stepped through ``_step_shared``: the outputs it names
(``present``, ``action_mask``, ...) are the env's own read-only tensors, the same objects until a
reconfiguration replaces them, so no per-step copies of them are made (``_step`` returns copies).

Entry ``[b, t]`` of a batch: robot b saw S(t) (``sensation``, ``present``, ``action_mask``,
``configuration``, and every other observation key the env emits with it, e.g. the arm's ``raw`` and the
NXT env's ``link_up``: a step lost to a dead link stays visible in the batch), obtained novelty N(t) and
reward R(t) (``("agent", "novelty")``, ``("agent", "reward")``), updated the previous action with TD error
X(t) (``("agent", "td_error")``), and chose ``action`` a(t) with Q-values ``("agent", "q")`` = Q(S(t), ·);
``("next", ...)`` holds S(t+1) and the env's own ``reward`` (0) and ``done``/``terminated``;
``("collector", "traj_ids")`` is b (a robot is never reset) and ``("collector", "step")`` is t (agent
steps since the start of the run). :func:`time_major` gives the ``[T, B]`` rows with flat keys that the
run log reads.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import partial
from typing import Any, Protocol

import torch
from tensordict import TensorDict, TensorDictBase

from curiotorch.tdcompat import entries, env_outputs, set_trusted, tensordict_trusted

OBS_KEYS = ("sensation", "present", "action_mask", "configuration")
OUT_KEYS = ("action", "novelty", "reward", "td_error", "q")
AGENT_KEYS = ("novelty", "reward", "td_error", "q")  # under "agent" in a batch (the agent's policy keys)
DONE_KEYS = ("done", "terminated")
NOT_OBSERVATIONS = ("action", "reward", "done", "terminated", "truncated", "next")  # env outputs, not S(t)
OWN_KEYS = ("action", "agent", "collector", "next", *OUT_KEYS, "step")  # keys of a batch or its time_major


def time_major(batch: TensorDictBase) -> TensorDict:
    """A collector batch (TorchRL's ``[B, T]`` layout) as ``[T, B]`` rows with flat keys: S(t)'s
    observation keys, ``action``, ``novelty``, ``reward``, ``td_error``, ``q`` (the agent's) and ``step``.

    Views, not copies (row t is ``batch[:, t]``); what the run log (trace, TensorBoard, clips) reads."""
    got = entries(batch)
    out = {k: v.transpose(0, 1) for k, v in got.items() if isinstance(v, torch.Tensor) and k not in DONE_KEYS}
    agent = entries(got["agent"])
    out.update({k: agent[k].transpose(0, 1) for k in AGENT_KEYS if k in agent})
    out["step"] = entries(got["collector"])["step"].transpose(0, 1)
    b, t = batch.batch_size
    return tensordict_trusted(out, batch_size=(t, b))


class Agent(Protocol):
    """The agent contract of docs/interfaces.md (``curiotorch.agent.CuriousAgent``).

    Optional: ``output_rows(n, m)`` and ``step_into(values, present, labels, available, actions, rows, j)``,
    which the collector then uses instead of ``step`` (the same numbers, without per-step output tensors).
    """

    def step(self, values, present, labels, available, actions) -> Any: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, sd: dict) -> None: ...


class CuriousCollector:
    """Iterable of ``[B, T]`` TensorDict batches (TorchRL's layout) from ``env`` driven by ``agent``; learning
    is online.

    Args:
        env: a TorchRL ``EnvBase`` following docs/interfaces.md (batch size ``[B]``).
        agent: an object with ``step(values, present, labels, available, actions)`` (docs/interfaces.md).
        frames_per_batch: robot-steps per yielded batch; must be a multiple of B.
        total_frames: robot-steps in all (a multiple of B); ``-1`` runs forever.
        fast_path: call ``env._step`` directly (default, :func:`curiotorch.tdcompat.env_outputs`) instead of
            ``env.step``.
        fused: let an env that offers it (``env.fused_loop(agent)``: the arm at B = 1 with a native agent,
            :mod:`curiotorch.envs.arm.fused`) run stretches of steps in C (default); the same numbers as
            stepping through Python, which ``False`` forces.

    ``state_dict()`` / ``load_state_dict()`` hold the collector's position and the last observation, so that
    together with the agent's and the env's state dicts a run continues exactly where it stopped.
    """

    def __init__(
        self,
        env,
        agent: Agent,
        frames_per_batch: int,
        total_frames: int = -1,
        *,
        fast_path: bool = True,
        fused: bool = True,
    ) -> None:
        self.env = env
        self.agent = agent
        self.batch_size = int(math.prod(env.batch_size)) if len(env.batch_size) else 1
        if len(env.batch_size) != 1:
            raise ValueError(f"env batch_size must be [B], got {list(env.batch_size)}")
        b = self.batch_size
        if frames_per_batch <= 0 or frames_per_batch % b:
            raise ValueError(f"frames_per_batch={frames_per_batch} must be a positive multiple of B={b}")
        if total_frames != -1 and (total_frames < 0 or total_frames % b):
            raise ValueError(f"total_frames={total_frames} must be -1 or a non-negative multiple of B={b}")
        self.frames_per_batch = frames_per_batch
        self.total_frames = total_frames
        self.steps_per_batch = frames_per_batch // b
        self.total_steps = -1 if total_frames == -1 else total_frames // b
        self.fast_path = fast_path
        self.fused = fused
        self.step = 0
        self.configuration_names: dict[int, str] = {}
        self.reconfigurations: list[dict[str, Any]] = []
        self._obs: TensorDictBase | None = None

    # ------------------------------------------------------------------ TorchRL-style iteration
    def __iter__(self) -> Iterator[TensorDict]:
        while self.total_steps == -1 or self.step < self.total_steps:
            n = self.steps_per_batch
            if self.total_steps != -1:
                n = min(n, self.total_steps - self.step)
            yield self.rollout(n)

    def __len__(self) -> int:
        if self.total_steps == -1:
            raise TypeError("an endless collector (total_frames=-1) has no length")
        return math.ceil(max(self.total_steps - self.step, 0) / self.steps_per_batch)

    def start(self) -> TensorDictBase:
        """Reset the env and note S(0), once (later calls, and a loaded state, return the current S(t)).

        Iterating starts the collector too. A run that checkpoints before its first step calls this first,
        so that the env's state it saves is the state the run continues from: resetting the env advances
        it (the arm's reset observation draws sensor noise).
        """
        if self._obs is None:
            self._obs = self.env.reset()
            obs = self._obs
            conf, present, mask = obs.get("configuration"), obs.get("present"), obs.get("action_mask")
            self._note_configuration(conf, self.step, present, mask)
        return self._obs

    def _note_configuration(
        self, conf: torch.Tensor, step: int, present: torch.Tensor, mask: torch.Tensor
    ) -> None:
        """Remember the name of each configuration index and log a reconfiguration.

        The record lists the labels present and the actions available now (for any robot of the batch).
        """
        env = self.env
        here = present.any(0).tolist()
        available = mask.any(0).tolist()
        name = str(getattr(env, "configuration_name", ""))
        names = getattr(env, "configuration_names", None)  # per index, when robots differ (the arm's faults)
        for idx in conf.unique().tolist():
            own = names[idx] if isinstance(names, list) and 0 <= idx < len(names) else name
            self.configuration_names.setdefault(int(idx), str(own))
        self.reconfigurations.append(
            {
                "step": step,
                "configuration": conf.tolist(),
                "name": name,
                "labels": [lab for lab, p in zip(env.slot_labels, here, strict=True) if p and lab],
                "actions": [a for a, m in zip(env.action_names, available, strict=True) if m],
            }
        )

    def rollout(self, n: int) -> TensorDict:
        """Run ``n`` agent steps of all robots and return them as a ``[B, n]`` TensorDict (module doc)."""
        env, agent = self.env, self.agent
        obs = self.start()
        sens, present = obs.get("sensation"), obs.get("present")
        mask, conf = obs.get("action_mask"), obs.get("configuration")
        step_fn = partial(env_outputs, env) if self.fast_path else self._slow_step
        # an env whose constant outputs (present, action_mask, ...) are its own read-only tensors, the same
        # objects until it replaces them (ArmEnv._step_shared): no per-step copies of those to make
        shared = getattr(env, "SHARED_OUTPUTS", ()) if self.fast_path else ()
        # _step neither overridden by a subclass nor wrapped on the instance (video.observe_steps, a patch)
        if shared and "_step" not in vars(env) and getattr(type(env)._step, "calls_step_shared", False):
            step_fn = env._step_shared
        else:
            shared = ()
        check_present, check_mask = "present" not in shared, "action_mask" not in shared
        same_conf = "configuration" in shared  # replaced, never written into: identity means unchanged
        extra = self._extra_keys(obs)  # the env's other observation keys (raw, link_up, ...)
        rows: dict[str, list[torch.Tensor]] = {k: [] for k in (*OBS_KEYS, *extra, *OUT_KEYS)}
        b = self.batch_size
        r_sens, r_pres, r_mask, r_conf = (rows[k].append for k in OBS_KEYS)
        r_act, r_nov, r_rew, r_td, r_q = (rows[k].append for k in OUT_KEYS)
        r_extra = [rows[k].append for k in extra]
        cur = [obs.get(k) for k in extra]
        # an agent that can write its outputs into preallocated rows (CuriousAgent) saves the per-step tensors
        step_into = getattr(agent, "step_into", None)
        out_rows = agent.output_rows(n, mask.shape[1]) if step_into is not None else None
        nxt = obs
        start = self.step
        ptrs = {sens.data_ptr(), *[v.data_ptr() for v in cur]}
        ptrs.update([present.data_ptr()] if check_present else [])
        ptrs.update([mask.data_ptr()] if check_mask else [])
        copy = False
        small = self.batch_size <= 16
        conf_list = conf.tolist() if small else None
        # the arm at B = 1 with a native agent: stretches of steps in C (curiotorch/envs/arm/fused.py)
        loop = None
        if self.fused and out_rows is not None and step_fn == getattr(env, "_step_shared", None):
            make = getattr(env, "fused_loop", None)
            loop = make(agent) if callable(make) and extra == ("raw",) else None
        if loop is not None:
            c = sens.shape[1]
            sens_rows, raw_rows = torch.empty(n + 1, b, c), torch.empty(n + 1, b, c)
        i = 0
        while i < n:
            if loop is not None:
                k, got_obs = loop.run(sens, present, mask, out_rows, i, n - i, sens_rows[i:], raw_rows[i:])
                if k:  # S(i) as it was, S(i + 1 .. i + k - 1) from the loop's rows
                    r_sens(sens)
                    rows["sensation"].extend(sens_rows[i + 1 : i + k].unbind(0))
                    r_extra[0](cur[0])
                    rows["raw"].extend(raw_rows[i + 1 : i + k].unbind(0))
                    for key, v in (("present", present), ("action_mask", mask), ("configuration", conf)):
                        rows[key].extend([v] * k)
                    i += k
                    if got_obs is None:  # S(i + k) is the loop's last row
                        sens, cur = sens_rows[i], [raw_rows[i]]
                        nxt = env._observation(sens, cur[0], True)
                    else:  # the last step's observation came from the Python read-out
                        nxt = got_obs
                        got = entries(nxt)
                        sens, cur = got["sensation"], [got["raw"]]
                    ptrs = {sens.data_ptr(), cur[0].data_ptr()}
                    continue
            if out_rows is not None:
                action = step_into(sens, present, env.slot_labels, mask, env.action_names, out_rows, i)
            else:
                out = agent.step(sens, present, env.slot_labels, mask, env.action_names)
                action = out.action
                r_act(action)
                r_nov(out.novelty)
                r_rew(out.reward)
                r_td(out.td_error)
                r_q(out.q)
            if copy:  # the env reuses its output buffers: keep our own copies (of what it does not share)
                sens = sens.clone()
                present = present.clone() if check_present else present
                mask = mask.clone() if check_mask else mask
                conf = conf.clone() if "configuration" not in shared else conf
                cur = [v.clone() for v in cur]
            r_sens(sens)
            r_pres(present)
            r_mask(mask)
            r_conf(conf)
            for r, v in zip(r_extra, cur, strict=True):
                r(v)
            set_trusted(nxt, "action", action)  # the agent's action is [B] int64: nothing to validate
            nxt = step_fn(nxt)
            got = entries(nxt)
            sens, present = got["sensation"], got["present"]
            mask, new_conf = got["action_mask"], got["configuration"]
            if extra:
                cur = [got[k] for k in extra]
            if not copy:
                new_ptrs = {sens.data_ptr()}
                if check_present:
                    new_ptrs.add(present.data_ptr())
                if check_mask:
                    new_ptrs.add(mask.data_ptr())
                if cur:
                    new_ptrs.update([v.data_ptr() for v in cur])
                copy = not new_ptrs.isdisjoint(ptrs)  # a buffer of the last step came back
                ptrs = new_ptrs
            i += 1
            if new_conf is conf and same_conf:  # a shared output: the same tensor is the same configuration
                continue
            # a few ints: comparing Python lists is cheaper than a tensor op (and B <= 16 is the hot case)
            new_list = new_conf.tolist() if small else None
            if (new_list != conf_list) if small else not torch.equal(new_conf, conf):
                self._note_configuration(new_conf, start + i, present, mask)
            conf, conf_list = new_conf, new_list
        self._obs = nxt
        self.step = start + n
        # S(start..start+n) stacked once, [B, n + 1]: the root is S(t), "next" S(t + 1) (two views)
        r_sens(sens)
        r_pres(present)
        r_mask(mask)
        r_conf(conf)
        for r, v in zip(r_extra, cur, strict=True):
            r(v)
        seen = {k: torch.stack(rows[k], 1) for k in (*OBS_KEYS, *extra)}
        # the env's reward and done flags, all 0 / False by the contract (these envs never finish: the
        # fast path relies on it already), made once per batch instead of gathered step by step
        seen.update({k: torch.zeros(b, n + 1, 1, dtype=torch.bool) for k in DONE_KEYS})
        if out_rows is not None:
            outs = {k: v for k, v in out_rows.tensors().items() if k in OUT_KEYS}
        else:
            outs = {k: torch.stack(rows[k]) for k in OUT_KEYS}
        shape = torch.Size([b, n])
        root = {k: v[:, :n] for k, v in seen.items()}
        root["action"] = outs["action"].transpose(0, 1)
        root["agent"] = tensordict_trusted({k: outs[k].transpose(0, 1) for k in AGENT_KEYS}, shape)
        ids = torch.arange(b).unsqueeze(1).expand(b, n)
        steps = torch.arange(start, start + n).unsqueeze(0).expand(b, n)
        root["collector"] = tensordict_trusted({"traj_ids": ids, "step": steps}, shape)
        later = {k: v[:, 1:] for k, v in seen.items()}
        later["reward"] = torch.zeros(b, n, 1)
        root["next"] = tensordict_trusted(later, shape)
        return tensordict_trusted(root, shape)

    def _extra_keys(self, obs: TensorDictBase) -> tuple[str, ...]:
        """The observation keys of the env beyond :data:`OBS_KEYS`, in the env's order (they reach the batch
        as the env emits them: ``raw``, the NXT env's ``link_up``, ...)."""
        spec = getattr(self.env, "observation_spec", None)
        have = set(obs.keys())
        keys = list(spec.keys()) if spec is not None else [k for k in have if k not in NOT_OBSERVATIONS]
        extra = tuple(k for k in keys if isinstance(k, str) and k not in OBS_KEYS and k in have)
        own = list(OWN_KEYS)
        clash = [k for k in extra if k in own]
        if clash:
            raise ValueError(f"env observation keys {clash} clash with the collector's own keys {own}")
        return extra

    def _slow_step(self, td: TensorDictBase) -> TensorDictBase:
        return self.env.step(td).get("next")

    # ------------------------------------------------------------------ exact resume
    def state_dict(self) -> dict[str, Any]:
        """Position and last observation (plain tensors/ints/strings: loads with ``weights_only=True``).

        Only once started (:meth:`start`, or iterating): taking the state never resets the env, so the env's
        state saved beside it, before or after it, is the state that goes with this observation.
        """
        obs = self._obs
        if obs is None:
            raise RuntimeError("CuriousCollector.state_dict: the collector has not started (call start() "
                               "first: it resets the env, and the env's state must be saved after that)")
        return {
            "step": self.step,
            "obs": {k: v.clone() for k, v in obs.items() if isinstance(v, torch.Tensor) and k != "action"},
            "configuration_names": {int(k): v for k, v in self.configuration_names.items()},
            "reconfigurations": [dict(r) for r in self.reconfigurations],
        }

    def load_state_dict(self, sd: dict[str, Any]) -> None:
        self.step = int(sd["step"])
        self._obs = TensorDict(dict(sd["obs"]), batch_size=self.env.batch_size)
        self.configuration_names = {int(k): str(v) for k, v in sd["configuration_names"].items()}
        self.reconfigurations = [dict(r) for r in sd["reconfigurations"]]

    def shutdown(self) -> None:
        """TorchRL collectors have ``shutdown``; this one holds no workers, so it only drops references."""
        self._obs = None
