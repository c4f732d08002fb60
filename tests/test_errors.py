"""User-facing failures of ``python -m curiotorch.train``: one line on stderr, exit status 2, no traceback;
``--debug`` / ``CURIOTORCH_DEBUG=1`` show the traceback (curiotorch/train.py ``report_failure``)."""

from __future__ import annotations

import pytest

from curiotorch import native
from curiotorch.train import main

TINY = ["steps=20", "logging=minimal", "logging.log_every=10"]


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_missing_nxt_port_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = main(["env=nxt", "env.port=/dev/nonexistent-rfcomm-port", *TINY])
    assert code == 2
    line = one_line(capsys)
    assert "rfcomm" in line and "--debug" in line
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


def test_debug_shows_the_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CURIOTORCH_DEBUG", "1")
    assert main(["env=nxt", "env.port=/dev/nonexistent-rfcomm-port", *TINY]) == 2
    assert "Traceback" in capsys.readouterr().err


@pytest.fixture
def small_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main([*TINY, "name=r"]) == 0
    capsys.readouterr()
    return tmp_path / "runs" / "r"


def test_unreadable_run_config_is_one_line(small_run, capsys):
    (small_run / "config.yaml").write_bytes(b"\x00\xff: [unclosed")
    (small_run / "metrics.json").unlink()
    assert main([f"resume={small_run}"]) == 2
    assert "cannot read" in one_line(capsys)


def test_resume_with_another_batch_size_is_one_line(small_run, capsys):
    cfg = (small_run / "config.yaml").read_text()
    (small_run / "config.yaml").write_text(cfg.replace("batch_size: 1", "batch_size: 2"))
    (small_run / "metrics.json").unlink()
    assert main([f"resume={small_run}"]) == 2
    line = one_line(capsys)
    assert "does not fit this run" in line and "batch" in line


def test_no_compiler_is_said_once_and_an_error_with_backend_native(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(native, "_tried", True)
    monkeypatch.setattr(native, "_lib", None)
    monkeypatch.setattr(native, "_reason", "no C compiler found (tried cc, gcc, clang)")
    from curiotorch import train

    monkeypatch.setattr(train, "_NOTED", set())
    assert main([*TINY, "name=a"]) == 0
    assert main([*TINY, "name=b"]) == 0
    err = capsys.readouterr().err
    assert err.count("slower torch path") == 1 and "no C compiler" in err
    assert main([*TINY, "name=c", "agent.backend=native"]) == 2
    line = one_line(capsys)
    assert line.startswith("config error:") and "no C compiler" in line
