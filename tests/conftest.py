import sys
from pathlib import Path

# tests/toy_env.py and tests/toy_agent.py are importable helpers for the collector/train tests.
sys.path.insert(0, str(Path(__file__).parent))


# --fuzz: long Hypothesis runs (>= 10^5 examples per property, no deadline); CI runs the bounded default.
FUZZ_EXAMPLES = 100_000


def pytest_addoption(parser):
    parser.addoption("--fuzz", action="store_true", default=False,
                     help=f"run Hypothesis property tests with {FUZZ_EXAMPLES} examples each")


def pytest_configure(config):
    if config.getoption("--fuzz"):
        from hypothesis import HealthCheck, settings

        settings.register_profile("fuzz", max_examples=FUZZ_EXAMPLES, deadline=None,
                                  suppress_health_check=list(HealthCheck))
        settings.load_profile("fuzz")
