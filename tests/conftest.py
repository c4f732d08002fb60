import contextlib
import sys
from pathlib import Path

# tests/toy_env.py and tests/toy_agent.py are importable helpers for the collector/train tests.
sys.path.insert(0, str(Path(__file__).parent))


def pytest_addoption(parser):
    """``--fuzz``: the Hypothesis property tests run >= 10^4 examples instead of their bounded CI count."""
    with contextlib.suppress(ValueError):  # already added (another conftest or plugin): same meaning
        parser.addoption("--fuzz", action="store_true", default=False, help="long Hypothesis fuzz runs")
