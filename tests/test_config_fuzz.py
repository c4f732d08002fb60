"""Property tests of the config loader (curiotorch/config.py): any override strings give either a valid,
finite config or a ConfigError, never another exception. Bounded in CI; ``pytest --fuzz`` runs 10^4."""

from __future__ import annotations

import contextlib
import math

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from curiotorch.config import ConfigError, check_memory, compose, expand_sweeps, validate  # noqa: E402

KEYS = ["steps", "seed", "batch_size", "name", "runs_dir", "resume", "agent.alpha", "agent.epsilon",
        "agent.tau", "agent.gamma", "agent.som_shape", "agent.backend", "agent.max_labels", "logging.window",
        "logging.log_every", "logging.trace", "env.noise", "env", "schedule", "network", "logging", "+env.x",
        "hydra.run.dir", "~steps", "nope", "agent.nope"]
VALUES = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "1e-320", "null", "true", "[6,6]", "[0]", "[1,2,3]",
                     "{a:1}", "arm", "paper", "perceptron", "minimal", "''", "a/b", "..", "0,1", "range(3)",
                     "${steps}", "${oops}", "ab\\x00c", "١٢٣", "１２"]),
    st.text(max_size=12),
)
OVERRIDE = st.one_of(
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), VALUES),
    st.text(max_size=20),
)


def fuzz_count(request, ci: int) -> int:
    return 10_000 if request.config.getoption("--fuzz", default=False) else ci


def test_config_loader_gives_a_config_or_a_config_error(request):
    @settings(max_examples=fuzz_count(request, 15), deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(OVERRIDE, max_size=3))
    def check(overrides):
        try:
            cfg = compose(overrides)
        except ConfigError:
            return
        validate(cfg)  # what compose returns is valid and finite
        for key in ("steps", "seed", "batch_size"):
            v = cfg[key]
            assert v is None or (isinstance(v, int) and v >= 0), (key, v)
        for v in cfg.agent.values():
            assert not isinstance(v, float) or math.isfinite(v)
        with contextlib.suppress(ConfigError):  # a clear error or nothing
            check_memory(cfg, available=2**40)

    check()


def test_sweep_expansion_gives_jobs_or_a_config_error(request):
    @settings(max_examples=fuzz_count(request, 150), deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(OVERRIDE, max_size=4), st.booleans())
    def check(overrides, multirun):
        try:
            jobs = expand_sweeps(overrides, multirun)
        except ConfigError:
            return
        assert jobs and all(isinstance(j, list) for j in jobs)

    check()


@pytest.mark.parametrize("override, match", [
    ("agent.alpha=nan", "network.alpha=nan: expected a finite number"),
    ("agent.tau=inf", "novelty.tau=inf: expected a finite number"),
    ("batch_size=1000000000", r"batch_size=1000000000: expected an integer in \[1, 100000000\]"),
    ("steps=10000000000000", "expected an integer in"),
    ("seed=-1", "expected an integer in"),
    ("logging.window=0", "logging.window=0"),
])
def test_bad_numbers_are_named(override, match):
    with pytest.raises(ConfigError, match=match):
        compose([override])


def test_memory_is_checked_before_anything_is_allocated():
    cfg = compose(["batch_size=10000000"])
    with pytest.raises(ConfigError, match=r"batch_size=10000000 .* needs about \d+\.\d GiB .* available"):
        check_memory(cfg, available=8 * 2**30)
    check_memory(compose([]), available=8 * 2**30)
