"""`selos-companion`: exit codes and one-line errors, never a traceback."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli import main

ROOT = Path(__file__).resolve().parent.parent


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("selos-companion: error: ")
    return err[0]


@pytest.mark.parametrize(
    ("argv", "text"),
    [
        (["run", "--connect", "udp://x:1"], "--connect: 'udp://x:1': expected udp:HOST:PORT"),
        (["run", "--connect", "udpin:127.0.0.1:1", "--config", "nope.yaml"], "nope.yaml: file"),
        (["upload", "nope.waypoints", "--connect", "udpin:127.0.0.1:1"], "cannot read mission"),
        (["report", "nope.mcap"], "nope.mcap: cannot read log"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, text, capsys, monkeypatch, tmp_path) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert text in one_line(capsys)


def test_a_file_that_is_not_a_mission(tmp_path, capsys) -> None:
    bad = tmp_path / "m.waypoints"
    bad.write_text("QGC WPL 110\n0\t0\t0\t16\n")
    assert main(["upload", str(bad), "--connect", "udpin:127.0.0.1:1"]) == 2
    assert "m.waypoints:2: wrong field count" in one_line(capsys)


def test_download_from_nobody_exits_1_after_the_timeout(tmp_path, capsys, silent_port) -> None:
    port = silent_port
    started = time.monotonic()
    code = main(["download", str(tmp_path / "m.plan"), "--connect", f"udpout:127.0.0.1:{port}",
                 "--timeout", "0.5"])  # fmt: skip
    waited_s = time.monotonic() - started
    # the option, not the 10 s default: a wait never ends early, and only a timeout of 10 s
    # (the bug this guards against) would reach the upper bound: past the 0.5 s, the wait
    # overruns by one 0.1 s poll, so 10 s is a margin of 16 for a machine that runs this
    # process at a sixteenth of its speed
    assert code == 1 and 0.5 <= waited_s < 10.0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        f"selos-companion: error: no autopilot heartbeat on udpout:127.0.0.1:{port} within "
        "0.5 s (is the autopilot running, and is the URL right?)"
    )
    assert not (tmp_path / "m.plan").exists()


def test_run_against_an_unreachable_autopilot_exits_1_without_a_traceback(silent_port) -> None:
    port = silent_port
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "companion.cli", "run", "--connect", f"udpout:127.0.0.1:{port}",
         "--connect-timeout", "1"],
        capture_output=True, text=True, env=env, timeout=30,
    )  # fmt: skip
    assert proc.returncode == 1  # after --connect-timeout 1, as the line says (not 30 s)
    assert proc.stderr.strip() == (
        f"selos-companion: error: no autopilot heartbeat on udpout:127.0.0.1:{port} within 1 s "
        "(is the autopilot running, and is the URL right?)"
    )
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_upload_warns_about_a_mission_the_companion_will_refuse(
    tmp_path, capsys, silent_port
) -> None:
    from companion.missions.files import read_mission, write_mission
    from companion.missions.model import MAV_CMD_NAV_LOITER_UNLIM, Mission, MissionItem

    mission = read_mission(ROOT / "missions" / "paper.waypoints")
    old = mission.items[1]
    loiter = MissionItem(**{**{f: getattr(old, f) for f in old.__slots__},
                            "command": MAV_CMD_NAV_LOITER_UNLIM})  # fmt: skip
    path = tmp_path / "loiter.plan"
    write_mission(path, Mission(home=mission.home, items=(mission.items[0], loiter)))
    port = silent_port
    assert (
        main(["upload", str(path), "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "0.3"])
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == (
        "selos-companion: warning: selos-companion run will refuse this mission: mission: item 2: "
        "navigation command 17 (NAV_LOITER_UNLIM) is not supported, only NAV_WAYPOINT (16)"
    )


def test_an_unwritable_log_path_is_bad_input_naming_the_path(tmp_path, capsys) -> None:
    # a folder is made when missing; a path under a plain file cannot be
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    code = main(
        ["run", "--connect", "udpin:127.0.0.1:0", "--log", str(blocker / "x.mcap"),
         "--connect-timeout", "0.5"]
    )  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"selos-companion: error: {blocker}")


def test_run_and_upload_on_port_0_name_the_port_they_bound(tmp_path, capsys) -> None:
    # `run` says it on a line of its own, `upload` in its waiting line; the error names it too
    assert main(["run", "--connect", "udpin:127.0.0.1:0", "--connect-timeout", "0.3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err
    found = re.fullmatch(r"selos-companion: listening on udpin:127\.0\.0\.1:(\d+)", err[0])
    assert found is not None and int(found.group(1)) != 0, err
    assert f"no autopilot heartbeat on udpin:127.0.0.1:{found.group(1)} within 0.3 s" in err[1]
    path = ROOT / "missions" / "paper.waypoints"
    assert main(["upload", str(path), "--connect", "udpin:127.0.0.1:0", "--timeout", "0.3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    found = re.fullmatch(
        r"selos-companion: waiting for an autopilot on udpin:127\.0\.0\.1:(\d+) \(up to 0\.3 s\)",
        err[0],
    )
    assert found is not None and int(found.group(1)) != 0, err
