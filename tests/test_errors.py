"""User-facing failures of ``python -m curiotorch.train``: one line on stderr, exit status 2, no traceback;
``--debug`` / ``CURIOTORCH_DEBUG=1`` show the traceback (curiotorch/train.py ``report_failure``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from curiotorch import native
from curiotorch.train import main

ROOT = Path(__file__).resolve().parents[1]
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
    monkeypatch.setattr(native._KERNEL, "_tried", True)
    monkeypatch.setattr(native._KERNEL, "_lib", None)
    monkeypatch.setattr(native._KERNEL, "_reason", "no C compiler found (tried cc, gcc, clang)")
    from curiotorch import train

    monkeypatch.setattr(train, "_NOTED", set())
    assert main([*TINY, "name=a"]) == 0
    assert main([*TINY, "name=b"]) == 0
    err = capsys.readouterr().err
    assert err.count("slower torch path") == 1 and "no C compiler" in err
    assert main([*TINY, "name=c", "agent.backend=native"]) == 2
    line = one_line(capsys)
    assert line.startswith("config error:") and "no C compiler" in line


BAD_FLOW = "name: bad\nsteps: 100\nschedule:\n  - {step: 0, attach: compass\n  - {step: 5, attach: touch}\n"
AT = "line 5, column 5: "  # where the parser finds the second entry instead of the first one's '}'


def test_a_yaml_error_in_a_schedule_names_file_line_and_column(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.yaml").write_text(BAD_FLOW)
    assert main([f"schedule.name={tmp_path / 'bad.yaml'}", *TINY]) == 2
    line = one_line(capsys)
    assert f"{tmp_path / 'bad.yaml'}: {AT}the schedule is invalid YAML: expected ',' or '}}'" in line, line
    assert "flow mapping at line 4, column 5" in line
    assert not (tmp_path / "runs").exists()


def test_a_yaml_error_in_a_catalogue_or_a_config_names_file_line_and_column(tmp_path, monkeypatch, capsys):
    import shutil

    from curiotorch.config import ConfigError, compose
    from curiotorch.envs.arm.env import ARM_DIR

    monkeypatch.chdir(tmp_path)
    cat = tmp_path / "catalogue.yaml"
    cat.write_text((ARM_DIR / "catalogue.yaml").read_text() + "extra: {a: 1\n")
    assert main([f"env.catalogue={cat}", *TINY]) == 2
    line = one_line(capsys)
    assert f"{cat}: line " in line and ", column " in line and "the catalogue is invalid YAML" in line, line
    # a group file of the configs (here a copy of them, as $CURIOTORCH_CONFIGS)
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    (tmp_path / "configs" / "schedule" / "paper.yaml").write_text("name: paper\n  oops: 1\n")
    monkeypatch.setenv("CURIOTORCH_CONFIGS", str(tmp_path / "configs"))
    with pytest.raises(ConfigError, match=r"schedule/paper\.yaml: line 2, column 7: invalid YAML: mapping"):
        compose([])


def test_a_yaml_error_in_a_sweep_file_or_a_port_map_names_file_line_and_column(tmp_path):
    from curiotorch.ablate import load_sweep_file
    from curiotorch.config import ConfigError
    from curiotorch.envs.nxt.devices import PortMapError, load_yaml

    (tmp_path / "sweep.yaml").write_text(BAD_FLOW)
    with pytest.raises(ConfigError, match=rf"sweep\.yaml: {AT}invalid YAML"):
        load_sweep_file(str(tmp_path / "sweep.yaml"))
    (tmp_path / "ports.yaml").write_text(BAD_FLOW)
    with pytest.raises(PortMapError, match=rf"ports\.yaml: {AT}invalid YAML"):
        load_yaml(tmp_path / "ports.yaml")


def test_a_yaml_error_in_a_run_config_names_line_and_column(small_run, capsys):
    (small_run / "config.yaml").write_text("steps: [20\n")
    (small_run / "metrics.json").unlink()
    assert main([f"resume={small_run}"]) == 2
    line = one_line(capsys)
    assert "cannot read" in line and "(line 2, column 1: invalid YAML: expected ',' or ']'" in line, line
