"""Every bad input to either command line: exit 2, exactly one line on stderr naming the file
and the key (or the option), no traceback.

The table runs each case through the CLI's `main` in this process (the same code path as
the installed scripts, which call `sys.exit(main())`); a few cases run again as real
processes to show that nothing is added at interpreter exit, and a closed stdout pipe ends
quietly with 141.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from companion import cli as companion_cli
from sim_bridge import cli as bridge_cli

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"
PAPER_WPL = (ROOT / "missions" / "paper.waypoints").read_text()

SCENARIO = """\
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
waypoints_ned_m: [[10, 5], [14, 22]]
duration_s: 5
"""
WPL_HEADER = "QGC WPL 110\n"
WPL_HOME = "0\t0\t0\t16\t0\t0\t0\t0\t41.9794\t2.8214\t0\t1\n"
PLAN_OK = """{"fileType": "Plan", "version": 1, "groundStation": "t", "mission": {"version": 2,
 "firmwareType": 3, "vehicleType": 12, "plannedHomePosition": [41.9794, 2.8214, 0],
 "items": []}, "geoFence": {"version": 2, "polygons": [], "circles": []},
 "rallyPoints": {"version": 2, "points": []}}"""
GRID = "name: g\nscenarios: [s.yaml]\n"
VEHICLE = (ROOT / "sim_bridge" / "sim" / "vehicles" / "girona500.yaml").read_text()
URL = "udpin:127.0.0.1:9"  # never opened: every case fails before the link


def scenario(extra: str = "", *, base: str = SCENARIO) -> str:
    return base + extra


def with_mission(name: str) -> str:
    return "origin: {lat_deg: 41.9794, lon_deg: 2.8214}\nduration_s: 5\nmission: " + name + "\n"


Case = tuple[str, list[str], dict[str, str | bytes], str]

# (cli, argv ({d} is the case's folder), files to write there, text the one line must contain)
CASES: list[Case] = [
    # --- selos-bridge simulate: scenario files --------------------------------------------------
    ("bridge", ["simulate", "{d}/nope.yaml"], {}, "nope.yaml: file not found"),
    ("bridge", ["simulate", "{d}/s.yaml"], {"s.yaml": "origin: [1, 2\n"}, "s.yaml: invalid YAML"),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("duration_s: 9\n")},
        "s.yaml: invalid YAML at line 4: duplicate key 'duration_s' (first given at line 3)",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("guidance:\n  law: llos\n  r_min_m: 1\n  law: ilos\n")},
        "s.yaml: invalid YAML at line 7: duplicate key 'law' (first given at line 5)",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("colour: red\n")},
        "s.yaml: colour: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("guidance: {r_mn_m: 1}\n")},
        "s.yaml: guidance.r_mn_m: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("guidance: {speed_m_s: fast}\n")},
        "s.yaml: guidance.speed_m_s: expected a number, got 'fast'",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("guidance: {law: pid}\n")},
        "s.yaml: guidance.law: expected one of",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("current: {speed_m_s: .nan}\n")},
        "s.yaml: current.speed_m_s: expected a finite number",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": SCENARIO.replace("duration_s: 5", "duration_s: .inf")},
        "s.yaml: duration_s",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("sim: {step_s: 0.5}\n")},
        "s.yaml: sim: step_s must be in",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("sim: {guidance_rate_hz: 1000}\n")},
        "s.yaml: sim: guidance_rate_hz",
    ),
    # ... values no finite run can use (1e-300 is a number: YAML 1.2's exponent form)
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("sim: {step_s: 1e-300}\n")},
        "s.yaml: sim: step_s must be in [0.0001, 0.01] s, got 1e-300",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("sim: {guidance_rate_hz: 1e-3}\n")},
        "s.yaml: sim: guidance_rate_hz must be in [1, 100], got 0.001",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("guidance: {speed_m_s: 1e300}\n")},
        "s.yaml: guidance: speed_m_s must be at most 20 m/s, got 1e+300",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("autopilot: {yaw_mode: pid}\n")},
        "s.yaml: autopilot.yaw_mode: expected one of",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("current: {speed_m_s: 1, variation: {period_s: 0}}\n")},
        "s.yaml: current.variation: period_s must be > 0",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("current: {variation: {sped_amplitude_m_s: 1}}\n")},
        "s.yaml: current.variation.sped_amplitude_m_s: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {
            "s.yaml": SCENARIO.replace("[[10, 5], [14, 22]]", "[[10, 5]]")
            + "guidance: {first_leg_from: first_waypoint}\n"
        },
        "s.yaml: waypoints_ned_m: first_leg_from: first_waypoint needs at least two waypoints",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": SCENARIO.replace("[[10, 5], [14, 22]]", "[[10, 5], [1]]")},
        "s.yaml: waypoints_ned_m[1]: expected [north_m, east_m]",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("mission: m.waypoints\n")},
        "s.yaml: waypoints_ned_m: give exactly one of waypoints_ned_m or mission",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": SCENARIO.replace("origin", "orign")},
        "s.yaml: orign: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": "- 1\n- 2\n"},
        "s.yaml: expected a mapping of keys at the top level",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": b"name: \xff\xfe\n"},
        "s.yaml: not a UTF-8 text file",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("vehicle: submarine9\n")},
        "s.yaml: vehicle: 'submarine9' is neither a built-in vehicle",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("vehicle: v.yaml\n"), "v.yaml": VEHICLE + "colour: yellow\n"},
        "v.yaml: colour: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("vehicle: v.yaml\n"), "v.yaml": VEHICLE.replace("m11:", "m11: -1 #")},
        "v.yaml: top level: m11 must be a finite number > 0, got -1.0",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("vehicle_params: {m12: 3}\n")},
        "s.yaml: vehicle_params.m12: unknown key",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("limits: {tau_x_n: 0}\n")},
        "s.yaml: limits: tau_x_n must be > 0",
    ),
    # ... mission files named by a scenario (QGC WPL 110 and .plan)
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": with_mission("nope.waypoints")},
        "s.yaml: mission: {d}/nope.waypoints: cannot read mission file",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": with_mission("m.waypoints"), "m.waypoints": WPL_HEADER + "0\t0\t0\t16\n"},
        "m.waypoints:2: wrong field count: expected 12",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {
            "s.yaml": with_mission("m.waypoints"),
            "m.waypoints": WPL_HEADER + WPL_HOME.replace("41.9794", "north"),
        },
        "m.waypoints:2: field 'lat' is not a number: 'north'",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {
            "s.yaml": with_mission("m.waypoints"),
            "m.waypoints": WPL_HEADER + WPL_HOME + "1\t0\t77\t16\t0\t0\t0\t0\t41.98\t2.822\t0\t1\n",
        },
        "m.waypoints:3: unknown frame 77: MAV_FRAME is 0..21",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {
            "s.yaml": with_mission("m.waypoints"),
            "m.waypoints": WPL_HEADER + WPL_HOME + "1\t0\t2\t16\t0\t0\t0\t0\t41.98\t2.822\t0\t1\n",
        },
        "m.waypoints: item 1: NAV_WAYPOINT in frame 2 (MISSION), expected a global frame",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": with_mission("m.plan"), "m.plan": '{"fileType": "Plan", "mission": ['},
        "m.plan:1: not valid JSON",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": with_mission("m.plan"), "m.plan": PLAN_OK.replace('"items": []', '"items": 5')},
        "m.plan: mission: items must be a list, got int",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {
            "s.yaml": with_mission("m.plan"),
            "m.plan": PLAN_OK.replace('"plannedHomePosition": [41.9794, 2.8214, 0],', ""),
        },
        "m.plan: mission: missing key 'plannedHomePosition'",
    ),
    # ... options
    (
        "bridge",
        ["simulate", str(PAPER_YAML), "--guidance", "pid"],
        {},
        "selos-bridge simulate: error: argument --guidance: invalid choice: 'pid'",
    ),
    ("bridge", ["simulate"], {}, "the following arguments are required: scenario"),
    (
        "bridge",
        ["simulate", str(PAPER_YAML), "--log", "{d}/file/run.mcap"],
        {"file": ""},
        "{d}/file/run.mcap: cannot create log",
    ),
    (
        "bridge",
        ["simulate", str(PAPER_YAML), "--sideslip"],
        {},
        "unrecognized arguments: --sideslip",
    ),
    ("bridge", ["bogus"], {}, "selos-bridge: error: argument COMMAND: invalid choice: 'bogus'"),
    # --- selos-bridge serve ------------------------------------------------------------------
    (
        "bridge",
        ["serve", "{d}/s.yaml", "--link", URL],
        {"s.yaml": scenario("duration_s: 9\n")},
        "s.yaml: invalid YAML at line 4: duplicate key",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", URL, "--speedup", "nan"],
        {},
        "--speedup: expected a number in (0, 1000], got nan",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", URL, "--speedup", "fast"],
        {},
        "argument --speedup: invalid float value: 'fast'",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", "tcp:127.0.0.1:5760"],
        {},
        "--link 'tcp:127.0.0.1:5760': expected udpin",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", URL, "--duration", "-1"],
        {},
        "--duration: expected a number > 0, got -1.0",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", URL, "--ekf-delay", "inf"],
        {},
        "--ekf-delay: expected a number >= 0, got inf",
    ),
    (
        "bridge",
        ["serve", str(PAPER_YAML), "--link", URL, "--noise-seed", "x"],
        {},
        "argument --noise-seed: invalid int value",
    ),
    # --- selos-bridge sweep ------------------------------------------------------------------
    ("bridge", ["sweep", "{d}/g.yaml"], {}, "the following arguments are required: --out"),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "colour: red\n", "s.yaml": SCENARIO},
        "g.yaml: colour: unknown key",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "name: h\n", "s.yaml": SCENARIO},
        "g.yaml: invalid YAML at line 3",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": "name: g\nscenarios: []\n"},
        "g.yaml: scenarios: expected a non-empty list",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "parameters: {guidance.r_min_m: [0.8, -1]}\n", "s.yaml": SCENARIO},
        "g.yaml: the run with guidance.r_min_m=-1: {d}/s.yaml: guidance: r_min_m must be a finite"
        " number > 0, got -1.0",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "parameters: {guidance.r_mn_m: [1]}\n", "s.yaml": SCENARIO},
        "g.yaml: the run with guidance.r_mn_m=1: {d}/s.yaml: guidance.r_mn_m: unknown key",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "variants: [{law: pid}]\n", "s.yaml": SCENARIO},
        "g.yaml: the run with guidance.law='pid': {d}/s.yaml: guidance.law: expected one of",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "variants: [{law: llos, label: [a]}]\n", "s.yaml": SCENARIO},
        "g.yaml: variants[0]: expected law: a name, sideslip: true or false, label: a string",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "current_directions_deg: [0, east]\n", "s.yaml": SCENARIO},
        "g.yaml: current_directions_deg[1]: expected a number, got 'east'",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "seeds: 5\n", "s.yaml": SCENARIO},
        "g.yaml: seeds: expected a non-empty list",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID},
        "s.yaml: file not found",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o"],
        {"g.yaml": GRID + "repeats: 0\n", "s.yaml": SCENARIO},
        "g.yaml: repeats: expected an integer >= 1, got 0",
    ),
    (
        "bridge",
        ["sweep", "{d}/g.yaml", "--out", "{d}/o", "--workers", "0"],
        {},
        "argument --workers: expected an integer in 1..1024, got 0",
    ),
    # --- selos-bridge figures ----------------------------------------------------------------
    (
        "bridge",
        ["figures", "--out", "{d}/file/figs"],
        {"file": ""},
        "{d}/file/figs: Not a directory",
    ),
    ("bridge", ["figures", "--dpi", "300"], {}, "unrecognized arguments: --dpi"),
    # --- selos-companion run -----------------------------------------------------------------
    ("companion", ["run"], {}, "selos-companion run: error: the following arguments are required"),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/nope.yaml"],
        {},
        "nope.yaml: file not found",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "link:\n  telemetry_rate_hz: 20\n  telemetry_rate_hz: 25\n"},
        "c.yaml: invalid YAML at line 3: duplicate key 'telemetry_rate_hz'",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "link: {sysid: 1}\n"},
        "c.yaml: link.sysid: unknown key",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "depth: {gain_per_s: 0}\n"},
        "c.yaml: depth: gain_per_s must be in (0, 10]",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "link: {max_lead_s: 5}\n"},
        "c.yaml: link: max_lead_s must be in [0, 2] s",
    ),
    (
        "bridge",
        ["simulate", "{d}/s.yaml"],
        {"s.yaml": scenario("depth: {gain: 1}\n")},
        "s.yaml: depth.gain: unknown key",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "link: {telemetry_rate_hz: 5}\n"},
        "c.yaml: link: telemetry_rate_hz must be",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "end: {action: hold, disarm: true}\n"},
        "c.yaml: end.action",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "guidance: {law: selos_continuous, a: 1.0, c: 0.01, r_min_m: 3}\n"},
        "c.yaml: guidance: selos_continuous gains",
    ),
    (
        "companion",
        ["run", "--connect", URL, "--config", "{d}/c.yaml"],
        {"c.yaml": "mission: {deadline_s: .inf}\n"},
        "c.yaml: mission.deadline_s",
    ),
    ("companion", ["run", "--connect", "udp://x:1"], {}, "--connect: 'udp://x:1'"),
    (
        "companion",
        ["run", "--connect", URL, "--connect-timeout", "0"],
        {},
        "argument --connect-timeout: expected a number > 0",
    ),
    ("companion", ["run", "--connect", URL, "--signing-key", " "], {}, "--signing-key: empty key"),
    # --- selos-companion upload / download ---------------------------------------------------
    (
        "companion",
        ["upload", "{d}/nope.waypoints", "--connect", URL],
        {},
        "nope.waypoints: cannot read mission file",
    ),
    (
        "companion",
        ["upload", "{d}/m.waypoints", "--connect", URL],
        {"m.waypoints": "QGC WPL 120\n" + WPL_HOME},
        "m.waypoints:1: bad header",
    ),
    (
        "companion",
        ["upload", "{d}/m.waypoints", "--connect", URL],
        {"m.waypoints": WPL_HEADER + WPL_HOME.replace("\t1\n", "\t1\t7\n")},
        "m.waypoints:2: wrong field count",
    ),
    (
        "companion",
        ["upload", "{d}/m.waypoints", "--connect", URL],
        {"m.waypoints": WPL_HEADER + WPL_HOME.replace("0\t0\t0\t16", "0\t0\tx\t16")},
        "m.waypoints:2: field 'frame' is not an integer: 'x'",
    ),
    (
        "companion",
        ["upload", "{d}/m.plan", "--connect", URL],
        {"m.plan": "{]"},
        "m.plan:1: not valid JSON",
    ),
    (
        "companion",
        ["upload", "{d}/m.plan", "--connect", URL],
        {
            "m.plan": PLAN_OK.replace(
                '"items": []',
                '"items": [{"type": "SimpleItem", "command": 16,'
                ' "frame": 99, "autoContinue": true, "params": [0, 0, 0, 0,'
                " 41.98, 2.822, 0]}]",
            )
        },
        "m.plan: mission.items[0]: unknown frame 99",
    ),
    (
        "companion",
        ["upload", "{d}/m.plan", "--connect", URL],
        {"m.plan": PLAN_OK.replace('"fileType": "Plan"', '"fileType": "Mission"')},
        "m.plan: fileType is 'Mission'",
    ),
    (
        "companion",
        ["upload", "{d}/m.plan", "--connect", URL],
        {"m.plan": PLAN_OK.replace('"items": []', '"items": [{"type": "SimpleItem"}]')},
        "m.plan: mission.items[0]: missing key 'command'",
    ),
    (
        "companion",
        ["upload", "{d}/m.plan", "--connect", URL],
        {"m.plan": PLAN_OK.replace('"items": []', '"items": [7]')},
        "m.plan: mission.items[0]: expected a JSON object, got int",
    ),
    (
        "companion",
        ["upload", "{d}/m.waypoints", "--connect", URL, "--system-id", "300"],
        {"m.waypoints": PAPER_WPL},
        "argument --system-id: expected 1..255, got 300",
    ),
    (
        "companion",
        ["upload", "{d}/m.waypoints", "--connect", URL, "--timeout", "soon"],
        {"m.waypoints": PAPER_WPL},
        "argument --timeout: expected a number, got 'soon'",
    ),
    (
        "companion",
        ["download", "{d}/out.plan", "--connect", "serial:/dev/ttyX"],
        {},
        "--connect: 'serial:/dev/ttyX'",
    ),
    (
        "companion",
        ["download", "{d}/out.plan", "--connect", URL, "--system-id", "0"],
        {},
        "argument --system-id: expected 1..255, got 0",
    ),
    (
        "companion",
        ["download", "{d}/out.plan", "--connect", URL, "--signing-key", ""],
        {},
        "--signing-key: empty key",
    ),
    (
        "companion",
        ["download", "--connect", URL],
        {},
        "selos-companion download: error: the following arguments are required: OUT",
    ),
    # --- selos-companion run --http / page.http (the operator's page) -----------------------
    ("companion", ["run", "--connect", URL, "--http", "host:port"], {},
     "argument --http: expected [HOST:]PORT such as 8780 or 127.0.0.1:8780, got 'host:port'"),
    ("companion", ["run", "--connect", URL, "--http", "70000"], {},
     "argument --http: expected [HOST:]PORT such as 8780 or 127.0.0.1:8780, got '70000' "
     "(PORT 0..65535)"),
    ("companion", ["run", "--connect", URL, "--config", "{d}/c.yaml"],
     {"c.yaml": "page: {http: 'a b:8780'}\n"},
     "c.yaml: page: http: expected [HOST:]PORT"),
    ("companion", ["run", "--connect", URL, "--config", "{d}/c.yaml"],
     {"c.yaml": "page: {port: 8780}\n"}, "c.yaml: page.port: unknown key"),
    # --- selos-companion report --------------------------------------------------------------
    ("companion", ["report", "{d}/nope.mcap"], {}, "nope.mcap: cannot read log"),
    (
        "companion",
        ["report", "{d}/x.mcap"],
        {"x.mcap": "not an mcap file\n"},
        "x.mcap: not an MCAP file",
    ),
    ("companion", ["report"], {}, "the following arguments are required: RUN.mcap"),
    ("companion", ["bogus"], {}, "selos-companion: error: argument COMMAND: invalid choice"),
]

MAINS: dict[str, Callable[[list[str]], int]] = {
    "bridge": bridge_cli.main,
    "companion": companion_cli.main,
}


def _materialise(tmp_path: Path, argv: list[str], files: dict[str, str | bytes]) -> list[str]:
    for name, content in files.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    return [a.replace("{d}", str(tmp_path)) for a in argv]


def _case_id(case: Case) -> str:
    cli, argv, _, text = case
    return f"{cli}-{argv[0]}-{text[:40]}"


def test_the_table_covers_every_command() -> None:
    commands = {(cli, argv[0]) for cli, argv, _, _ in CASES}
    assert len(CASES) >= 40
    for pair in [("bridge", c) for c in ("simulate", "serve", "sweep", "figures")] + [
        ("companion", c) for c in ("run", "upload", "download", "report")
    ]:
        assert pair in commands, pair


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_bad_input_is_one_line_and_exit_2(case: Case, tmp_path: Path, capsys) -> None:
    cli, argv, files, text = case
    args = _materialise(tmp_path, argv, files)
    code = MAINS[cli](args)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1, lines
    prog = "selos-bridge" if cli == "bridge" else "selos-companion"
    assert lines[0].startswith(f"{prog}") and ": error: " in lines[0], lines[0]
    assert text.replace("{d}", str(tmp_path)) in lines[0]
    assert "Traceback" not in err and "usage:" not in err
    assert out == ""


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("SELOS_TRACEBACK", None)
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, text=True, timeout=60, **kwargs
    )


@pytest.mark.parametrize(
    ("args", "files", "text"),
    [
        (["-m", "sim_bridge.cli", "simulate", "{d}/s.yaml"],
         {"s.yaml": SCENARIO.replace("[[10, 5], [14, 22]]", "[[10, 5]]")
          + "guidance: {first_leg_from: first_waypoint}\n"},
         "selos-bridge: error: {d}/s.yaml: waypoints_ned_m: first_leg_from"),
        (["-m", "sim_bridge.mavlink.serve", str(PAPER_YAML), "--speedup", "x"], {},
         "selos-bridge serve: error: argument --speedup: invalid float value: 'x'"),
        (["-m", "companion.cli", "upload", "{d}/m.plan", "--connect", URL], {"m.plan": "{]"},
         "selos-companion: error: {d}/m.plan:1: not valid JSON"),
    ],
)  # fmt: skip
def test_the_real_processes_print_the_same_one_line(args, files, text, tmp_path: Path) -> None:
    result = _run(_materialise(tmp_path, args, files), capture_output=True)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(text.replace("{d}", str(tmp_path)))
    assert result.stdout == ""


def test_help_is_still_the_usage_and_exit_0(capsys) -> None:
    assert bridge_cli.main(["simulate", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: selos-bridge simulate") and "--no-sideslip" in out
    assert companion_cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: selos-companion") and all(
        f"    {c} " in out for c in ("run", "upload", "download", "report")
    )


def test_a_closed_stdout_pipe_ends_quietly_with_141() -> None:
    # the reader is gone before the first line is written: every write fails with EPIPE
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        result = _run(
            ["-m", "sim_bridge.cli", "simulate", str(PAPER_YAML)],
            stdout=write_end,
            stderr=subprocess.PIPE,
        )
    finally:
        os.close(write_end)
    assert (result.returncode, result.stderr) == (141, "")


def test_a_bug_is_one_line_naming_its_type(monkeypatch, capsys) -> None:
    # not bad input: exit 1, and the line says where to look
    def broken(args: object) -> int:
        raise KeyError("lost")

    monkeypatch.setattr(bridge_cli, "_cmd_figures", broken)
    monkeypatch.delenv("SELOS_TRACEBACK", raising=False)
    assert bridge_cli.main(["figures"]) == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert line == "selos-bridge: internal error: KeyError: 'lost' (SELOS_TRACEBACK=1 shows where)"


def test_exponent_numbers_are_numbers_and_an_empty_run_prints_a_summary(
    tmp_path: Path, capsys
) -> None:
    # `1e-2` is a number (PyYAML alone reads it as a string), and a mission already done at
    # engagement (its one waypoint is where the vehicle starts) has no saturation to show
    path = tmp_path / "s.yaml"
    path.write_text(
        "origin: {lat_deg: 41.9794, lon_deg: 2.8214}\nwaypoints_ned_m: [[0, 0]]\n"
        "sim: {step_s: 1e-2}\nduration_s: 5e0\n"
    )
    assert bridge_cli.main(["simulate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "completed" in out and "  saturation     -" in out
