import sys
from pathlib import Path

# tests/toy_env.py and tests/toy_agent.py are importable helpers for the collector/train tests.
sys.path.insert(0, str(Path(__file__).parent))
