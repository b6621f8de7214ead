"""companion.settings: the companion's YAML, validated like scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.core.guidance import GuidanceParams, Law
from companion.engage import EndAction
from companion.errors import ConfigError
from companion.settings import CompanionConfig, EndMode, load_companion_config

ROOT = Path(__file__).resolve().parent.parent


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_defaults_are_the_paper_gains_and_mavlink_rates() -> None:
    c = load_companion_config(None)
    g = c.guidance
    assert (g.law, g.speed_m_s, g.r_min_m, g.a, g.c, g.acceptance_radius_m, g.sideslip) == (
        Law.SELOS_CONTINUOUS,
        1.0,
        0.8,
        1.001,
        0.001,
        0.8,
        True,
    )  # fmt: skip  (paper §6, MODEL.md §4)
    assert (c.link.telemetry_rate_hz, c.link.stale_after_s) == (20.0, 0.5)
    assert (c.mission.timeout_s, c.mission.item_timeout_s, c.mission.deadline_s) == (1.5, 0.25, 60)
    assert c.end.action is EndAction.HOLD


def test_the_example_file_is_the_defaults() -> None:
    assert load_companion_config(ROOT / "missions" / "companion.yaml") == CompanionConfig()


def test_a_partial_file_overrides_only_its_keys(tmp_path: Path) -> None:
    c = load_companion_config(
        write(tmp_path, "guidance: {law: ilos}\nend: {action: release, mode: poshold}\n")
    )
    assert c.guidance == GuidanceParams(law=Law.ILOS)
    assert (c.end.action, c.end.mode) == (EndAction.RELEASE, EndMode.POSHOLD)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("guidance: {r_mn_m: 1}\n", r"c\.yaml: guidance\.r_mn_m: unknown key \(expected one of a,"),
        ("bogus: 1\n", r"c\.yaml: bogus: unknown key"),
        ("link: {telemetry_rate_hz: 5}\n", r"link: telemetry_rate_hz must be in \[10, 50\]"),
        ("link: {stale_after_s: 3}\n", r"link: stale_after_s must be in \[0\.1, 3\) s"),
        ("link: {system_id: 0}\n", r"link: system_id must be in 1\.\.255"),
        ("guidance: {law: selos_continuous, a: 1.0}\n", r"guidance: selos_continuous gains"),
        ("end: {action: stop}\n", r"end\.action: expected one of hold, release, got 'stop'"),
        ("end: {mode: poshold}\n", r"end\.action: 'hold' keeps steering"),
        ("mission: {deadline_s: 1}\n", r"mission: deadline_s must be in \[timeout_s, 3600\] s"),
        ("link: [1, 2]\n", r"link: expected a mapping"),
        ("guidance: {speed_m_s: fast}\n", r"guidance\.speed_m_s: expected a number, got 'fast'"),
    ],
)
def test_bad_values_are_one_line_errors_naming_file_and_key(tmp_path, text, message) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        load_companion_config(write(tmp_path, text))
    assert "\n" not in str(err.value)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.yaml: file not found"):
        load_companion_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match=r"c\.yaml: invalid YAML at line \d"):
        load_companion_config(write(tmp_path, "guidance: {law: [\n"))
