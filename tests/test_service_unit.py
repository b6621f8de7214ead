"""The systemd unit in deploy/: systemd accepts it, and its command line is the companion's."""

from __future__ import annotations

import configparser
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from companion.cli import build_parser, timestamped_log_path

UNIT = Path(__file__).resolve().parent.parent / "deploy" / "selos-companion.service"


def unit_sections() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string(UNIT.read_text().replace("\\\n", " "))
    return parser


def exec_start() -> list[str]:
    return shlex.split(unit_sections()["Service"]["ExecStart"])


def test_the_unit_restarts_on_failure_after_the_network_and_logs_to_the_journal() -> None:
    unit = unit_sections()
    assert "network-online.target" in unit["Unit"]["After"].split()
    assert "network-online.target" in unit["Unit"]["Wants"].split()
    service = unit["Service"]
    assert service["Restart"] == "on-failure"
    assert service["RestartPreventExitStatus"] == "2"  # bad input: a restart will not mend it
    assert service["StandardOutput"] == service["StandardError"] == "journal"
    assert unit["Install"]["WantedBy"] == "multi-user.target"


def test_its_command_line_parses_as_a_companion_run() -> None:
    argv = exec_start()
    assert argv[0].endswith("/selos-companion")
    args = build_parser().parse_args(argv[1:])
    assert args.command == "run"
    assert args.config == "/etc/selos/companion.yaml"
    # the MCAP folder is the service's state directory
    state = unit_sections()["Service"]["StateDirectory"].split()
    assert args.log_dir == "/var/lib/" + state[-1]
    # parameters set over MAVLink are kept where the service may write (not in /etc)
    assert args.params == "/var/lib/" + state[0] + "/params.yaml"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not here")
def test_systemd_analyze_verifies_the_unit(tmp_path: Path) -> None:
    # verify checks that ExecStart is executable: point it at this environment's command
    companion = Path(sys.executable).with_name("selos-companion")
    assert companion.exists()
    text = UNIT.read_text().replace("/opt/selos/bin/selos-companion", str(companion))
    unit = tmp_path / UNIT.name
    unit.write_text(text)
    done = subprocess.run(
        ["systemd-analyze", "verify", str(unit)], capture_output=True, text=True, timeout=60
    )
    # a bad setting is only a warning (exit 0): the output must be empty as well
    assert done.returncode == 0 and done.stderr.strip() == "", done.stderr
    broken = tmp_path / "broken.service"
    broken.write_text(text.replace("Restart=on-failure", "Restart=sometimes"))
    bad = subprocess.run(
        ["systemd-analyze", "verify", str(broken)], capture_output=True, text=True, timeout=60
    )
    assert "sometimes" in bad.stderr  # the check above can fail


def test_log_dir_names_a_new_file_per_start(tmp_path: Path) -> None:
    t = 1_797_348_600.0  # 2026-12-15T15:30:00Z
    first = timestamped_log_path(tmp_path, t)
    assert first.name == "companion-20261215T153000Z.mcap"
    first.write_bytes(b"")
    assert timestamped_log_path(tmp_path, t).name == "companion-20261215T153000Z-1.mcap"


def test_log_and_log_dir_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(
            ["run", "--connect", "udpin:127.0.0.1:1", "--log", "a.mcap", "--log-dir", "d"]
        )
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err
