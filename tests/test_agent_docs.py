"""docs/agent.md's worked example, run as written: one class and one YAML file select a new network."""

from __future__ import annotations

import io
import re
import shutil
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def blocks(lang: str) -> list[str]:
    text = (ROOT / "docs" / "agent.md").read_text()
    return re.findall(rf"```{lang}\n(.*?)```", text, re.S)


def test_worked_example_selects_the_new_network(tmp_path, monkeypatch):
    code = next(b for b in blocks("python") if b.startswith("# mynets.py"))
    yaml = next(b for b in blocks("yaml") if b.startswith("# configs/network/bandit.yaml"))
    (tmp_path / "mynets.py").write_text(code)
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    (tmp_path / "configs" / "network" / "bandit.yaml").write_text(yaml)
    monkeypatch.setenv("CURIOTORCH_CONFIGS", str(tmp_path / "configs"))
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("mynets", None)
    from toy_env import ToyEnv

    from curiotorch.config import compose
    from curiotorch.train import make_agent, run

    cfg = compose(["network=bandit", "network.rate=0.3"])
    agent = make_agent(cfg)
    assert type(agent.network).__name__ == "BanditQ" and agent.network.rate == 0.3
    assert agent.backend == "torch"
    ov = ["network=bandit", "steps=120", "logging=minimal", f"runs_dir={tmp_path}", "name=bandit"]
    out = run(compose(ov), ov, env=ToyEnv(1, seed=1, reconfigure_at=50), out=io.StringIO())
    assert (out / "metrics.json").is_file()
    cfg = compose(["network._target_=mynets.BanditQ"])
    assert cfg.network.name == "BanditQ" and cfg.network.rate == 0.2
    q = make_agent(cfg).network
    q.grow(0, 2)
    assert torch.equal(q.q_values(torch.zeros(1, 0)), torch.zeros(1, 2))
