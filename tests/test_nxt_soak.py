"""The fault soak, bounded for CI: every fault kind at 5 % of telegrams over a pty and over socket://.

The full soak (10 000 steps per transport) is ``python -m curiotorch.nxt_soak``; docs/nxt.md reports
its figures.
"""

import pytest

from curiotorch.envs.nxt.emulator import FAULT_KINDS
from curiotorch.nxt_soak import soak


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_bounded_fault_soak(transport):
    r = soak(steps=200, rate=0.05, transport=transport, seed=3)
    assert all(r.injected[k] > 0 for k in FAULT_KINDS), r.injected
    assert r.spurious_reconfigurations == 0 and r.phantom_labels == [], r.line()
    assert r.non_finite_weights == 0 and r.no_action_steps == 0, r.line()
    assert r.lost_share <= 0.10, r.line()
    assert r.implausible_replies > 0  # corrupted payloads were caught, not believed
    assert r.motors_stopped, r.stop_error  # through the faults, which stay on at close
