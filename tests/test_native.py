"""The native kernels (curiotorch/native.py, csrc/*.c) against their references: the torch agent modules and
the arm's numpy read-out. Both kernels must give the same bits, not just close numbers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from test_agent import ACTIONS, LABELS, same_state, stream
from test_capabilities import CAPABILITIES, check_forced, forced_env

import curiotorch
from curiotorch import native
from curiotorch.agent import CuriousAgent
from curiotorch.collector import CuriousCollector
from curiotorch.envs.arm import ArmEnv, native_readout

torch.set_num_threads(1)
ALL = ["compass", "motor1", "accelerometer", "motor2", "touch"]


@pytest.fixture(scope="module", autouse=True)
def lib():
    if native.library() is None:
        # with a C compiler on the machine (CI has one) a kernel that does not build is a failure, not a skip
        if native._compiler() is not None and os.environ.get("CURIOTORCH_NATIVE", "1") != "0":
            pytest.fail(f"native kernels did not build, a C compiler exists: {native.unavailable_reason()}")
        pytest.skip(f"native kernels unavailable: {native.unavailable_reason()}")
    return native.library()


def bits(x: torch.Tensor) -> torch.Tensor:
    """A float tensor's bit pattern (NaN == NaN, -0.0 != 0.0), for exact comparisons."""
    return x.view(torch.int32 if x.dtype == torch.float32 else torch.int64) if x.is_floating_point() else x


def assert_same_state(a: CuriousAgent, b: CuriousAgent) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    sa.pop("config"), sb.pop("config")
    same_state(sa, sb, lambda x, y: torch.equal(bits(x), bits(y)))


CONFIGS = [
    {},
    {"activation": "sigmoid"},
    {"derivative": "analytic"},
    {"activation": "sigmoid", "derivative": "analytic", "gamma": 0.7, "alpha": 0.3},
    {"habituate_neighbours": True, "som_sigma": 0.0, "som_shape": (4, 5)},
    {"epsilon": 0.0, "f_plus_max": 0.8, "rho_minus": 7.0, "novelty_scale": 1.7},
    {"epsilon": 1.0, "tolerance": 0.05, "som_lr": 0.6, "tau": 9.0, "beta": 1.3},
    # the other motivations the kernel computes (native.MOTIVATIONS)
    {"motivation": "novelty"},
    {"motivation": {"name": "novelty", "scale": 0.3}, "activation": "sigmoid"},
    {"motivation": "none"},
    {"motivation": "progress"},
    {"motivation": {"name": "progress", "fast": 0.3, "slow": 0.07, "scale": 3.3}, "derivative": "analytic"},
    # tanh (curiotorch.portable's on both backends)
    {"activation": "tanh"},
    {"activation": "tanh", "derivative": "analytic", "alpha": 0.9},
]


@pytest.mark.parametrize("b", [1, 3])
@pytest.mark.parametrize("params", CONFIGS, ids=[str(i) for i in range(len(CONFIGS))])
def test_native_step_gives_the_torch_bits(b, params):
    """Whole trajectories through growth (labels at 30, actions at 60): every output and the final state
    are bit-identical (torch's kernels take their scalar paths at these sizes)."""
    nat = CuriousAgent(b, seed=5, backend="native", **params)
    ref = CuriousAgent(b, seed=5, backend="torch", **params)
    assert (nat.backend, ref.backend) == ("native", "torch")
    for t, (v, p, a) in enumerate(stream(b, 400, seed=b)):
        o, r = nat.step(v, p, LABELS, a, ACTIONS), ref.step(v, p, LABELS, a, ACTIONS)
        for k in ("action", "winner", "novelty", "reward", "td_error", "q"):
            assert torch.equal(bits(getattr(o, k)), bits(getattr(r, k))), (t, k)
    assert_same_state(nat, ref)


@pytest.mark.parametrize("backend", ["native", "torch"])
def test_batch_equals_single_robots_at_any_size(backend):
    """Robot b of 24 behaves bit for bit like a single robot, on both backends: torch's vector kernels take
    over at such sizes, but the sigmoid and the multiply-adds are curiotorch.portable's, whose bits do not
    depend on the vector width."""
    seeds = list(range(100, 124))
    data = list(stream(24, 200, seed=9))
    batch = CuriousAgent(24, seed=seeds, backend=backend, activation="sigmoid")
    outs = [batch.step(v, p, LABELS, a, ACTIONS) for v, p, a in data]
    for r in (0, 13, 23):
        single = CuriousAgent(1, seed=seeds[r], backend=backend, activation="sigmoid")
        for t, (v, p, a) in enumerate(data):
            o = single.step(v[r : r + 1], p[r : r + 1], LABELS, a[r : r + 1], ACTIONS)
            for k in ("action", "novelty", "reward", "td_error", "q"):
                assert torch.equal(bits(getattr(o, k)[0]), bits(getattr(outs[t], k)[r])), (r, t, k)


def test_native_drops_non_finite_values_like_the_torch_path():
    """curiotorch/guard.py's policy: a non-finite value makes its label absent for that step, out-of-range
    values are clamped, on both backends alike (bit for bit)."""
    import warnings

    from curiotorch.guard import SensationWarning

    agent = CuriousAgent(2, backend="native")
    data = list(stream(2, 40))
    for v, p, a in data[:29]:
        agent.step(v, p, LABELS, a, ACTIONS)
    ref = CuriousAgent(2, backend="torch")
    ref.load_state_dict(agent.state_dict())
    for t in range(29, 40):
        v, p, a = data[t]
        x = v.clone()
        x[1, 4], x[0, 0], x[1, 1] = (float("nan"), float("inf"))[t % 2], 1e6, -3e38
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SensationWarning)
            o, r = agent.step(x, p, LABELS, a, ACTIONS), ref.step(x, p, LABELS, a, ACTIONS)
        assert torch.equal(bits(o.q), bits(r.q)) and torch.equal(o.action, r.action)
    assert_same_state(agent, ref)


def test_step_into_rows_equals_step():
    data = list(stream(2, 90))
    a1, a2 = CuriousAgent(2, seed=3), CuriousAgent(2, seed=3)
    rows = a2.output_rows(len(data), len(ACTIONS))
    outs = [a1.step(v, p, LABELS, a, ACTIONS) for v, p, a in data]
    for j, (v, p, a) in enumerate(data):
        act = a2.step_into(v, p, LABELS, a, ACTIONS, rows, j)
        assert torch.equal(act, outs[j].action)
    got = rows.tensors()
    for k in ("action", "novelty", "reward", "td_error", "q", "winner"):
        assert torch.equal(bits(got[k]), bits(torch.stack([getattr(o, k) for o in outs]))), k
    with pytest.raises(ValueError, match="in order"):
        a2.step_into(*data[0][:2], LABELS, data[0][2], ACTIONS, rows, 5)
    with pytest.raises(ValueError, match="output_rows"):
        a2.step_into(*data[0][:2], LABELS, data[0][2], ACTIONS, a2.output_rows(4, 5), 0)


def test_collector_batches_do_not_depend_on_the_backend():
    batches = {}
    for backend in ("native", "torch"):
        env = ArmEnv(1, seed=2)
        agent = CuriousAgent(1, seed=2, backend=backend)
        batches[backend] = [td.clone() for td in CuriousCollector(env, agent, 150, total_frames=300)]
    for x, y in zip(batches["native"], batches["torch"], strict=True):
        keys = set(x.keys(include_nested=True, leaves_only=True))
        assert keys == set(y.keys(include_nested=True, leaves_only=True))
        for k in sorted(keys, key=str):
            assert torch.equal(bits(x[k]), bits(y[k])), k


def test_a_copied_agent_has_its_own_kernel():
    """deepcopy / pickle rebuild the kernel over the copy's own tensors: the copy and the original go on
    independently (the kernel holds raw pointers; a copied pointer would write into the original)."""
    import copy
    import pickle

    data = list(stream(2, 120))
    agent = CuriousAgent(2, seed=4)
    for v, p, a in data[:50]:
        agent.step(v, p, LABELS, a, ACTIONS)
    twins = [copy.deepcopy(agent), pickle.loads(pickle.dumps(agent))]
    assert all(t.backend == "native" and t._kernel is not agent._kernel for t in twins)
    for v, p, a in data[50:]:
        outs = [x.step(v, p, LABELS, a, ACTIONS) for x in (agent, *twins)]
        for o in outs[1:]:
            assert torch.equal(bits(o.q), bits(outs[0].q)) and torch.equal(o.action, outs[0].action)
    for t in twins:
        assert_same_state(agent, t)


def test_backend_choice_and_fallback(monkeypatch):
    assert CuriousAgent(1).backend == "native"  # auto, with the kernel built
    assert CuriousAgent(1, dtype="float64").backend == "torch"  # the kernel is float32
    assert CuriousAgent(1, activation="tanh").backend == "native"  # portable.tanh on both
    with pytest.raises(ValueError, match="valid choices"):
        CuriousAgent(1, backend="cuda")
    saved = CuriousAgent(1, backend="torch").state_dict()
    loaded = CuriousAgent(1, backend="native")
    loaded.load_state_dict(saved)  # the backend is the loading agent's choice, not the state's
    assert loaded.backend == "native"
    monkeypatch.setattr(native, "library", lambda: None)
    monkeypatch.setattr(native, "unavailable_reason", lambda: "no C compiler found")
    assert CuriousAgent(1).backend == "torch"
    with pytest.raises(ValueError, match="no C compiler found"):
        CuriousAgent(1, backend="native")


def test_build_goes_to_the_cache_folder_and_fails_clearly(tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    monkeypatch.setenv("CURIOTORCH_NATIVE_DIR", str(tmp_path / "cache"))
    lib = native._build()
    built = list((tmp_path / "cache").glob("curiotorch_native-*"))
    assert len(built) == 1 and lib.agent_step and not hasattr(lib, "arm_readout")  # the agent's kernel only
    assert native._build()._name == str(built[0])  # cached: the same file, not rebuilt
    readout = native_readout._build()  # the arm's read-out: a library of its own beside it
    assert readout.arm_readout and not hasattr(readout, "agent_step")
    built = [p.name for p in (tmp_path / "cache").glob("curiotorch_arm_readout-*")]
    assert built == [Path(readout._name).name]
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("CURIOTORCH_NATIVE_DIR", str(tmp_path / "file" / "cache"))  # cannot be created
    assert Path(native._build()._name).parent.parent == tmp_path / "tmp"  # the temporary folder instead
    monkeypatch.setenv("CURIOTORCH_NATIVE_DIR", str(tmp_path / "other"))
    monkeypatch.setenv("CC", "false")  # a compiler that fails
    monkeypatch.setattr(native, "_compiler", lambda: "false")
    with pytest.raises(RuntimeError, match="failed"):
        native._build()
    assert not list((tmp_path / "other").glob("*"))  # no half-written library left behind


# ---------------------------------------------------------------------------------------------- arm
def catalogue_with_extras(tmp_path: Path) -> Path:
    """The arm's catalogue plus a module with an unrounded label that leaves its declared range."""
    src = Path(curiotorch.__file__).parents[1] / "envs/arm"
    for name in ("robot.xml", "modules"):
        (tmp_path / name).symlink_to(src / name)
    (tmp_path / "schedules").mkdir()
    cat = (src / "catalogue.yaml").read_text() + (
        "  rawaccel:\n    mjcf: modules/accelerometer.xml\n    noise: {accel: 0.05}\n    labels:\n"
        "      ax: {kind: linear, sensor: accel, index: 0, scale: 1.0, round: none, clip: [-20, 20],"
        " range: [-1, 1]}\n"
        "      az: {kind: linear, sensor: accel, index: 2, scale: 0.5, offset: 0.25, round: floor,"
        " range: [-2, 2]}\n"
    )
    (tmp_path / "catalogue.yaml").write_text(cat)
    return tmp_path / "catalogue.yaml"


def readout_pair(b: int, **kw) -> tuple[ArmEnv, ArmEnv]:
    envs = ArmEnv(b, native_readout=True, **kw), ArmEnv(b, native_readout=False, **kw)
    assert envs[0]._readout.native is not None and envs[1]._readout.native is None
    return envs


@pytest.mark.parametrize("b, noise", [(1, 1.0), (3, 1.0), (1, 0.0)])
def test_native_readout_gives_the_numpy_bits_through_every_configuration(b, noise):
    nat, ref = readout_pair(b, seed=4, noise_scale=noise)
    tn, tr = nat.reset(), ref.reset()
    g = torch.Generator().manual_seed(b)
    plan = [(40, "attach", "accelerometer"), (80, "attach", "motor2"), (120, "attach", "touch"),
            (200, "detach", "compass"), (240, "detach", "motor1"), (280, "attach", "compass")]
    for t in range(320):
        for step, op, module in plan:
            if t == step:
                tn, tr = getattr(nat, op)(module), getattr(ref, op)(module)
        act = (tr["action_mask"].float() + torch.rand(tr["action_mask"].shape, generator=g)).argmax(1)
        tn["action"], tr["action"] = act, act.clone()
        tn, tr = nat.step(tn)["next"], ref.step(tr)["next"]
        for k in ("sensation", "raw", "present", "action_mask", "configuration"):
            assert torch.equal(bits(tn[k]), bits(tr[k])), (t, k)
    assert nat._noise.counter == ref._noise.counter


def test_native_readout_unrounded_and_clipped_labels(tmp_path):
    cat = catalogue_with_extras(tmp_path)
    sched = tmp_path / "schedules" / "all.yaml"
    sched.write_text(
        "name: all\nsteps: 1000\nschedule:\n"
        + "".join(f"  - {{step: 0, attach: {m}}}\n" for m in [*ALL[:2], *ALL[3:], "rawaccel"])
    )
    nat, ref = readout_pair(1, catalogue=cat, schedule=sched)
    tn, tr = nat.reset(), ref.reset()
    seen = []
    for t in range(150):
        tn["action"] = tr["action"] = torch.tensor([(t // 9) % 6])
        tn, tr = nat.step(tn)["next"], ref.step(tr)["next"]
        for k in ("sensation", "raw"):
            assert torch.equal(bits(tn[k]), bits(tr[k])), (t, k)
        seen.append(tn["raw"][0, -2].item())
    assert any(v != round(v) for v in seen)  # the unrounded label really is unrounded
    assert (tn["sensation"][0, -2] >= 0).all() and (tn["sensation"][0, -2] <= 1).all()
    assert nat._lay.readout.norm_clip


def test_heading_counts_follow_the_declared_range_on_both_readouts():
    """A heading declared [0, 179] counts 2 degrees (the compass's heading/2 register): the C and numpy
    read-outs give the same bits, and each count is the 1-degree heading halved, to within rounding."""
    root = Path(curiotorch.__file__).parents[1] / "envs/arm/variants"
    two = readout_pair(1, seed=3, catalogue=root / "compass-2deg.yaml")
    one = ArmEnv(1, seed=3, catalogue=root / "gear-3.yaml")
    tds = [e.reset() for e in (*two, one)]
    for t in range(60):
        for i, e in enumerate((*two, one)):
            tds[i]["action"] = torch.tensor([0 if t < 40 else 1])
            tds[i] = e.step(tds[i])["next"]
        assert torch.equal(bits(tds[0]["raw"]), bits(tds[1]["raw"])), t
        half, deg = float(tds[0]["raw"][0, 0]), float(tds[2]["raw"][0, 0])
        assert 0 <= half <= 179 and half == round(half)
        assert min(abs(half - deg / 2) % 180, 180 - abs(half - deg / 2) % 180) <= 1.0, (t, half, deg)
    assert two[0].label_ranges["degs"] == (0.0, 179.0)


def test_native_readout_reports_non_finite_physics_like_numpy():
    nat, ref = readout_pair(1)
    sd = nat._stepper.sensordata()
    sd[0, nat._lay.readout.g_cols[0]] = np.nan
    counter = nat._noise.counter
    with pytest.raises(FloatingPointError) as e_nat:
        nat._observe(sd)
    with pytest.raises(FloatingPointError) as e_ref:
        ref._observe(sd)
    assert str(e_nat.value) == str(e_ref.value) and "non-finite" in str(e_nat.value)
    assert nat._noise.counter == counter + nat._lay.readout.noise_std.size == ref._noise.counter


# The zero-argument run's trace (python -m curiotorch.train) on the robot it ran before the fidelity study
# made the 5:1 arm gear the default (envs/arm/variants/gear-3.yaml; docs/fidelity.md), md5 over the columns
# it had when this was recorded: refactoring must not change it by a bit (columns added later are left out).
PAPER_TRACE_COLUMNS = [
    "step", "robot", "configuration", "action", "reward", "novelty", "td_error", "s/degs", "s/speed4",
    "s/mov4", "s/xa", "s/ya", "s/za", "s/xt", "s/yt", "s/zt", "s/speed5", "s/mov5", "s/ad1", "q/A1", "q/A2",
    "q/A3", "q/A4", "q/A5", "q/A6",
]
PAPER_TRACE_MD5 = "451a874d5e6f025da8f30acd9cadeb7e"


def trace_md5(path: Path, columns=PAPER_TRACE_COLUMNS) -> str:
    import csv
    import gzip
    import hashlib
    import io

    rows = csv.reader(io.StringIO(gzip.decompress(path.read_bytes()).decode()))
    head = next(rows)
    idx = [head.index(c) for c in columns]
    h = hashlib.md5()
    for row in rows:
        h.update((",".join(row[i] for i in idx) + "\n").encode())
    return h.hexdigest()


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["native", "torch"])
@pytest.mark.parametrize("capability", [None, *CAPABILITIES])
def test_zero_argument_run_trace_is_unchanged(tmp_path, capability, backend):
    """The same md5 with either agent backend, under this run's CPU capability (None) and each other one
    torch can be forced to."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    if capability is not None:
        if torch.backends.cpu.get_cpu_capability() == CAPABILITIES[capability]:
            pytest.skip(f"{capability} is this run's own capability (the None case)")
        check_forced(capability)
        env = forced_env(capability)
    cmd = [sys.executable, "-m", "curiotorch.train", f"runs_dir={tmp_path}", "name=paper",
           "env.catalogue=envs/arm/variants/gear-3.yaml", f"agent.backend={backend}"]
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=900, check=False)
    assert res.returncode == 0, res.stderr
    assert f"{backend} backend" in res.stdout
    assert trace_md5(tmp_path / "paper" / "trace.csv.gz") == PAPER_TRACE_MD5


# The zero-argument run on the default arm (the 5:1 gear of the fidelity study), md5 over the same columns,
# recorded on the tree before issue 19's refactor (a5ae6d1) and after it: the same bits.
DEFAULT_ARM_TRACE_MD5 = "2f06f6f6da491cc24fb95404ac0846b8"


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["native", "torch"])
def test_zero_argument_run_on_the_default_arm_is_unchanged(tmp_path, backend):
    """``python -m curiotorch.train`` with nothing but an output folder: one trace, either backend."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    cmd = [sys.executable, "-m", "curiotorch.train", f"runs_dir={tmp_path}", "name=paper",
           f"agent.backend={backend}"]
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=900, check=False)
    assert res.returncode == 0, res.stderr
    assert trace_md5(tmp_path / "paper" / "trace.csv.gz") == DEFAULT_ARM_TRACE_MD5
