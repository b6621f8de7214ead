"""Every file the repository refers to is in the repository.

A user has only a clone: a citation of a design document, a path in a comment or a link in
the README that points outside it (or at a file that was moved) is a dead end. This scans
the tracked text files for the three kinds of reference the project uses and checks each:

- a design document by name (`MODEL.md §3`, `MAVLINK.md`): it must exist under `docs/`;
- a repository path (`sim_bridge/sim/plant.py`, `missions/paper.yaml`, `docs/figures/x.png`);
- a Markdown link or image `[text](target)` in a Markdown file, relative to that file,
  and its `#anchor` (a heading of the target, as GitHub names it), in-page ones included;
- a section of a document by its quoted heading (`MAVLINK.md "Setpoints"`,
  `docs/REAL_FIRMWARE.md, "On a real ArduSub SITL"`): the heading must exist there, so a
  section that moves to another document takes its references with it.

and that nothing refers to a folder above the repository (`../`-paths out of it).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Folders that hold outputs, environments or tool caches, not the project's files.
SKIP_DIRS = {".git", ".venv", "runs", "build", ".mypy_cache", ".pytest_cache", ".ruff_cache",
             ".hypothesis", "__pycache__"}  # fmt: skip
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".plan", ".waypoints", ".cfg", ".txt",
                 ".service", ""}  # fmt: skip
#: The design documents the code cites by bare name; they live in docs/.
DOC_NAME = re.compile(r"(?<![\w/.-])([A-Z][A-Z_]+\.md)\b")
#: Paths into the repository's own top-level folders.
REPO_PATH = re.compile(
    r"(?<![\w./-])((?:companion|sim_bridge|missions|tests|docs|deploy|\.ci)/[\w./-]*\w)"
)
MD_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
#: A document's section by its quoted heading: `MAVLINK.md "Setpoints"`, `X.md's table "T"`.
SECTION_REF = re.compile(r"\b([A-Z][A-Z_]+\.md)\)?(?:'s(?: table)?)?,? \"([^\"]+)\"")
#: Paths relative to the file that holds them (`../paper.yaml` in a grid, `../elsewhere/...`).
RELATIVE = re.compile(r"(?<![\w.])((?:\.\./)+[\w.-][\w./-]*)")
#: Absolute paths of the machine the project was written on are never a reference.
ABSOLUTE = re.compile(r"(?<![\w.])/(?:work|home|root|tmp)/[\w./-]+")
#: Upper-case Markdown names that are not documents of the repository: README.md (this
#: one or another project's), and the bench's report, written into its output folder.
FOREIGN_DOC_NAMES = {"README.md", "REPORT.md"}
#: Files whose text is patterns, not references.
PATTERN_FILES = {".gitignore"}


def _text_files() -> list[Path]:
    files = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if any(part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts):
            continue
        if path.is_file() and (path.suffix in TEXT_SUFFIXES or path.name == "Makefile"):
            try:
                files.append((path, path.read_text(encoding="utf-8")))
            except UnicodeDecodeError:
                continue
    return [p for p, _ in files]


FILES = _text_files()


def _is_pattern(target: str) -> bool:
    """A placeholder or glob (`docs/<topic>.md`, `missions/**/*.yaml`), not a file."""
    return any(ch in target for ch in "<>*{}$") or target.endswith("/...")


def headings(doc: Path) -> list[str]:
    """The Markdown headings of `doc` (outside fenced code), in order."""
    found: list[str] = []
    fenced = False
    for line in doc.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (match := re.match(r"#{1,6} (.+)", line)):
            found.append(match.group(1).strip())
    return found


def anchors(doc: Path) -> set[str]:
    """The anchors GitHub gives `doc`'s headings: lower case, punctuation dropped, spaces
    to dashes, a repeated one numbered (`-1`, `-2`)."""
    seen: dict[str, int] = {}
    out = set()
    for heading in headings(doc):
        text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).replace("`", "").lower()
        slug = re.sub(r"[^\w\- ]", "", text).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        out.add(slug if count == 0 else f"{slug}-{count}")
    return out


def names_a_section(section: str, doc: Path) -> bool:
    """A quoted section names a heading of `doc`: the whole heading, its start (headings
    carry a parenthesis or a subtitle: `Parameters (the companion's own, on compid 191)`),
    or the heading without its number (`13.7 Results, and what it took`)."""
    for heading in headings(doc):
        plain = re.sub(r"^[\d.]+ ", "", heading).replace("`", "")
        for name in (heading, plain):
            if name == section or re.match(re.escape(section) + r"\b", name):
                return True
    return False


def test_the_scan_sees_the_project() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    assert {"README.md", "docs/MODEL.md", "companion/core/guidance.py"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_references_resolve(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    if path == Path(__file__).resolve():
        return  # this file names the patterns it looks for
    if path.name in PATTERN_FILES:
        return
    missing: list[str] = []
    for match in ABSOLUTE.finditer(text):
        missing.append(f"{match.group(0)} (an absolute path)")
    for target in set(RELATIVE.findall(text)):
        resolved = (path.parent / target).resolve()
        if ROOT not in resolved.parents or not resolved.exists():
            missing.append(f"{target} (outside the repository or missing)")
    for name in set(DOC_NAME.findall(text)) - FOREIGN_DOC_NAMES:
        if not (ROOT / "docs" / name).is_file() and not (ROOT / name).is_file():
            missing.append(name)
    for target in set(REPO_PATH.findall(text)):
        target = target.rstrip(".")
        if _is_pattern(target) or "/" not in target:
            continue
        if not (ROOT / target).exists():
            missing.append(target)
    if path.suffix == ".md":
        for target in set(MD_LINK.findall(text)):
            if re.match(r"[a-z]+:", target) or _is_pattern(target):
                continue
            file_part, _, anchor = target.partition("#")
            resolved = (path.parent / file_part).resolve() if file_part else path
            if not resolved.exists() or (ROOT not in resolved.parents and resolved != ROOT):
                missing.append(f"[link] {target}")
            elif anchor and (resolved.suffix != ".md" or anchor not in anchors(resolved)):
                missing.append(f"[link] {target} (no such heading)")
    for name, section in set(SECTION_REF.findall(" ".join(text.split()))):
        doc = ROOT / "docs" / name if (ROOT / "docs" / name).is_file() else ROOT / name
        if name not in FOREIGN_DOC_NAMES and doc.is_file() and not names_a_section(section, doc):
            missing.append(f'{name} "{section}" (no such heading)')
    assert not missing, f"{path.relative_to(ROOT)} refers to what the repository lacks: {missing}"


def test_the_checker_catches_a_dead_reference() -> None:
    """The patterns match the forms the project writes (so the test above can fail)."""
    text = (
        "see MODEL.md §3, sim_bridge/sim/plant.py, [fig](docs/figures/x.png), ../elsewhere/design"
    )
    assert DOC_NAME.findall(text) == ["MODEL.md"]
    assert "sim_bridge/sim/plant.py" in REPO_PATH.findall(text)
    assert MD_LINK.findall(text) == ["docs/figures/x.png"]
    assert RELATIVE.findall(text) == ["../elsewhere/design"]
    assert not (ROOT / "../elsewhere/design").resolve().is_relative_to(ROOT)
    assert ABSOLUTE.findall("built in /work/main/.venv") == ["/work/main/.venv"]
    quoted = 'MAVLINK.md "Setpoints", docs/REAL_FIRMWARE.md, "On a real ArduSub SITL"'
    assert SECTION_REF.findall(quoted) == [
        ("MAVLINK.md", "Setpoints"),
        ("REAL_FIRMWARE.md", "On a real ArduSub SITL"),
    ]
    mavlink = ROOT / "docs" / "MAVLINK.md"
    assert names_a_section("Parameters", mavlink)  # "Parameters (the companion's own, ...)"
    assert not names_a_section("Param", mavlink) and not names_a_section("Bad radio", mavlink)


def test_anchors_are_githubs(tmp_path: Path) -> None:
    doc = tmp_path / "X.md"
    doc.write_text(
        "# The `path` mode, and [AUTO](y.md)\n## Logs\n```\n# not a heading\n```\n## Logs\n"
    )
    assert anchors(doc) == {"the-path-mode-and-auto", "logs", "logs-1"}
