"""`selos-bridge simulate` and scenario validation: exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.cli import main

PAPER_KEYS = {
    "completed",
    "mission_time_s",
    "xte_rms_m",
    "xte_max_m",
    "energy_kj",
    "saturation_fraction",
    "torque_reversals",
    "depth_rms_m",  # docs/MODEL.md §10: None for a mission without depths
    "depth_max_m",
    "law",
    "sideslip",
}


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = """\
name: t
origin: {lat_deg: 41.9794, lon_deg: 2.8214}
initial: {north_m: 0, east_m: 0, yaw_deg: 0}
current: {speed_m_s: 0.5, direction_deg: 90}
waypoints_ned_m: [[10, 0], [10, 10]]
duration_s: 60
"""


def test_json_output_is_one_object_with_the_contract_keys(paper_yaml, capsys) -> None:
    assert main(["simulate", str(paper_yaml), "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    metrics = json.loads(out[0])
    assert set(metrics) == PAPER_KEYS
    assert metrics["completed"] is True


def test_guidance_and_sideslip_overrides(paper_yaml, capsys) -> None:
    assert main(["simulate", str(paper_yaml), "--json", "--guidance", "ilos"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert (m["law"], m["sideslip"]) == ("ilos", False)  # ILOS uses position only
    assert main(["simulate", str(paper_yaml), "--json", "--no-sideslip"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert (m["law"], m["sideslip"]) == ("selos_continuous", False)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD + "colour: red\n", r"s\.yaml: colour: unknown key"),
        (
            GOOD.replace("duration_s: 60", "duration_s: long"),
            r"s\.yaml: duration_s: expected a number",
        ),
        (GOOD + "guidance: {r_mn_m: 1}\n", r"s\.yaml: guidance\.r_mn_m: unknown key"),
        (GOOD + "guidance: {r_min_m: fast}\n", r"s\.yaml: guidance\.r_min_m: expected a number"),
        (GOOD + "guidance: {law: pid}\n", r"s\.yaml: guidance\.law: expected one of selos, "),
        (GOOD + "guidance: {sideslip: 1}\n", r"guidance\.sideslip: expected true or false"),
        (
            GOOD + "guidance: {law: selos_continuous, a: 1.0, c: 0.01, r_min_m: 3}\n",
            r"s\.yaml: guidance: selos_continuous gains a=1, c=0\.01, r_min_m=3 .*need a >= ",
        ),
        (GOOD + "limits: {tau_n_nm: -5}\n", r"s\.yaml: limits: tau_n_nm must be > 0"),
        (GOOD.replace("origin: {lat_deg: 41.9794, lon_deg: 2.8214}\n", ""), r"origin: missing"),
        (GOOD + "vehicle: nautilus\n", r"s\.yaml: vehicle: 'nautilus' is neither a built-in"),
        (GOOD.replace("[[10, 0], [10, 10]]", "[[10, 0], [10]]"), r"waypoints_ned_m\[1\]: expected"),
        (GOOD + "sim: {step_s: 0.04}\n", r"s\.yaml: sim: step_s must be in \[0\.0001, 0\.01\]"),
        (GOOD + "vehicle_params: {m11: -1}\n", r"vehicle_params: m11 must be a finite number > 0"),
        ("[1, 2]\n", r"s\.yaml: expected a mapping of keys at the top level"),
        ("name: [unclosed\n", r"s\.yaml: invalid YAML at line 2"),
    ],
)
def test_bad_scenarios_exit_2_with_one_line(tmp_path, capsys, text: str, message: str) -> None:
    path = write(tmp_path, text)
    assert main(["simulate", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("selos-bridge: error: ")
    import re

    assert re.search(message, lines[0]), lines[0]


def test_missing_file_exits_2_without_traceback(tmp_path) -> None:
    missing = tmp_path / "nope.yaml"
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "simulate", str(missing)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"selos-bridge: error: {missing}: file not found"
    assert "Traceback" not in proc.stderr


def test_human_summary(paper_yaml, capsys) -> None:
    assert main(["simulate", str(paper_yaml)]) == 0
    out = capsys.readouterr().out
    assert "paper: selos_continuous (sideslip on): completed" in out
    assert "xte rms / max" in out


def test_noise_seed_gives_reproducible_noisy_runs_and_bad_seeds_exit_2(
    tmp_path: Path, capsys
) -> None:
    path = write(tmp_path, GOOD)

    def run(*extra: str) -> dict:
        assert main(["simulate", str(path), "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    clean = run()
    noisy = run("--noise-seed", "4")
    assert noisy == run("--noise-seed", "4")
    assert noisy["xte_rms_m"] != clean["xte_rms_m"] and noisy["completed"]
    assert main(["simulate", str(path), "--noise-seed", "-1"]) == 2
    err = capsys.readouterr().err
    assert "noise_seed" in err and "Traceback" not in err
