"""companion.settings: the companion's YAML, validated like scenarios."""

from __future__ import annotations

import enum
import re
from pathlib import Path

import pytest

from companion.core.guidance_params import GuidanceParams, Law
from companion.errors import ConfigError
from companion.settings import (
    AUTO,
    CompanionConfig,
    EndAction,
    EndMode,
    load_companion_config,
)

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


def _documented_defaults(text: str) -> list[tuple[str, str]]:
    """(dotted key, default) for each `| `key` | default | ... |` row of a key table; a row
    naming two keys (`a.b` / `c`, or `a.b`, `a.c`) with two defaults gives both."""
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].startswith("`"):
            continue
        keys = re.findall(r"`([a-z_.]+)`", cells[0])
        values = [v.strip().strip("`") for v in re.split(r"\s*[/,]\s*", cells[1])]
        if len(keys) != len(values):
            continue
        prefix = keys[0].rsplit(".", 1)[0] + "." if "." in keys[0] else ""
        for key, value in zip(keys, values):
            rows.append((key if "." in key else prefix + key, value))
    return rows


def _resolve(config: object, dotted: str) -> object:
    head, _, key = dotted.partition(".")
    if head == "guidance" and getattr(getattr(config, "from_autopilot", None), key, False):
        return AUTO  # decided from the autopilot at start (companion.run.autosetup)
    for name in dotted.split("."):
        config = getattr(config, name)
    return config


def _same(documented: str, actual: object) -> bool:
    if isinstance(actual, enum.Enum):
        actual = actual.value
    if documented == "null":
        return actual is None
    if documented in ("true", "false"):
        return actual is (documented == "true")
    try:
        return float(documented) == pytest.approx(float(actual), rel=0.005)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return documented == actual


@pytest.mark.parametrize(
    "doc", [ROOT / "companion" / "settings.py", ROOT / "docs" / "MODEL.md"], ids=lambda p: p.name
)
def test_the_documented_defaults_are_the_defaults(doc: Path) -> None:
    # GIVEN the key tables of the configuration's documentation (dotted keys only)
    rows = [(k, v) for k, v in _documented_defaults(doc.read_text()) if "." in k]
    rows = [(k, v) for k, v in rows if k.split(".")[0] in CompanionConfig.__dataclass_fields__]
    assert len(rows) >= (20 if doc.suffix == ".py" else 8)
    # THEN each default written there is what the companion uses without a file
    config = CompanionConfig()
    wrong = [(k, v, _resolve(config, k)) for k, v in rows if not _same(v, _resolve(config, k))]
    assert not wrong, wrong
