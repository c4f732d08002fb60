"""The streamed trace (curiotorch/runlog/trace.py, runlog/attention.py): metrics accumulated on the fly equal
the whole-array analysis, extra observation keys become columns, and resident memory stays flat over a long
run (bounded soak)."""

from __future__ import annotations

import gzip
import io
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from curiotorch.analysis.attention import phases, reconfiguration_steps, window_histograms
from curiotorch.runlog import AttentionStream, Trace

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benches"))


@pytest.mark.parametrize("b", [1, 3])
def test_attention_stream_equals_whole_array_analysis(b):
    g = np.random.default_rng(b)
    t, m, window = 1234, 5, 50
    act = g.integers(-1, m + 1, size=(t, b))  # -1 (no action) and one value past the slots
    conf = np.repeat(g.integers(0, 3, size=(t // 37 + 1, 1 if b == 1 else b)), 37, axis=0)[:t]
    if b == 3:
        conf[:600] = conf[:600, :1]  # robots share their configuration for a while, then not
    reward = g.random((t, b)).astype(np.float32)
    stream = AttentionStream(window)
    cuts = sorted(set(g.integers(1, t, size=9).tolist()))
    for s, e in zip([0, *cuts], [*cuts, t], strict=True):
        stream.update(conf[s:e], act[s:e], reward[s:e])
    assert np.array_equal(stream.histograms(m), window_histograms(act, m, window))
    for r in range(b):
        assert stream.phases(m)[r] == phases(conf[:, r], act[:, r], m)
        assert [p["start"] for p in stream.phases(m)[r][1:]] == reconfiguration_steps(conf[:, r])
    assert stream.population_phases(m) is None  # b == 1, or robots that parted ways
    same = AttentionStream(window)
    if b == 3:
        c3 = np.repeat(conf[:, :1], 3, axis=1)
        same.update(c3, act, reward)
        assert same.population_phases(m) == phases(c3[:, 0], act, m)
    assert abs(stream.mean_reward() - float(reward.astype(np.float64).mean())) < 1e-12


def batch(start: int, n: int, b: int, c: int, m: int, link: bool) -> TensorDict:
    g = torch.Generator().manual_seed(start)
    present = torch.rand(n, b, c, generator=g) < 0.7
    data = {
        "step": torch.arange(start, start + n)[:, None].expand(n, b),
        "configuration": torch.zeros(n, b, dtype=torch.long),
        "action": torch.randint(-1, m, (n, b), generator=g),
        "reward": torch.rand(n, b, generator=g),
        "novelty": torch.rand(n, b, generator=g),
        "td_error": torch.rand(n, b, generator=g),
        "sensation": torch.rand(n, b, c, generator=g) * present,
        "present": present,
        "q": torch.rand(n, b, m, generator=g),
        "action_mask": torch.ones(n, b, m, dtype=torch.bool),
        "raw": torch.rand(n, b, c, generator=g) * 1000 * present,
    }
    if link:
        data["link_up"] = torch.rand(n, b, generator=g) < 0.9
    return TensorDict(data, batch_size=[n, b])


@pytest.mark.parametrize("link", [False, True])
def test_trace_streams_segments_and_writes_extra_keys(tmp_path, link):
    """Every extra key the batches carry (``extra_keys=None``) becomes columns; the default
    ``logging.trace_extra`` keeps only ``link_up`` (the arm's ``raw`` stays out of the paper trace)."""
    pd = pytest.importorskip("pandas")
    b, c, m = 2, 3, 4
    trace = Trace(tmp_path / "seg", full=True, window=10, flush_frames=50)  # a segment every 25 steps
    for s in range(0, 120, 10):
        trace.append(batch(s, 10, b, c, m, link))
        assert (trace.end - trace.flushed) * b < 50 + 10 * b  # rows held in memory stay bounded
    assert len(trace.segments()) >= 3
    path = trace.write_csv(tmp_path / "t.csv.gz", ["a", None, "c"], ["A1", "A2", "A3", "A4"])
    df = pd.read_csv(io.BytesIO(gzip.decompress(path.read_bytes())))
    extra = ["link_up"] if link else []
    assert list(df.columns)[7:] == ["s/a", "s/c", "q/A1", "q/A2", "q/A3", "q/A4", *extra, "raw/a", "raw/c"]
    assert len(df) == 120 * b and df["step"].tolist() == np.repeat(np.arange(120), b).tolist()
    assert (df["raw/a"].isna() == df["s/a"].isna()).all()  # per-label extras are empty where absent
    if link:
        assert set(df["link_up"]) <= {0, 1}
    # the same rows in one go give the same bytes (blocks do not depend on segmentation)
    whole = Trace(tmp_path / "one", full=True, window=10)
    for s in range(0, 120, 10):
        whole.append(batch(s, 10, b, c, m, link))
    other = whole.write_csv(tmp_path / "u.csv.gz", ["a", None, "c"], ["A1", "A2", "A3", "A4"])
    assert other.read_bytes() == path.read_bytes()
    only = Trace(tmp_path / "two", full=True, window=10, extra_keys=["link_up"])
    for s in range(0, 20, 10):
        only.append(batch(s, 10, b, c, m, link))
    written = only.write_csv(tmp_path / "v.csv.gz", ["a", None, "c"], ["A1", "A2", "A3", "A4"])
    cols = pd.read_csv(written).columns
    assert [k for k in cols if k.startswith("raw") or k == "link_up"] == extra


def test_bounded_memory_soak(tmp_path):
    """A long toy run (no MuJoCo) keeps resident memory flat after warm-up, in the loop and in its outputs;
    ``benches/memory_soak.py`` runs the 10^6-step arm version."""
    from memory_soak import soak
    from toy_agent import ToyAgent
    from toy_env import ToyEnv

    steps = 20_000
    res = soak(steps, warm=0.2, sample_s=0.05, runs_dir=str(tmp_path),
               overrides=("logging.log_every=500", "logging.checkpoint_every=5000"),
               env=ToyEnv(1, seed=2, reconfigure_at=250), agent=ToyAgent(1, seed=2))
    assert res["samples"] > 10
    assert res["loop_growth"] <= 0.05 and res["finish_growth"] <= 0.05, res
