"""Every file the repository refers to is in the repository.

A user has only a clone: a citation of a design document, a path in a comment or a link in
the README that points outside it (or at a file that was moved) is a dead end. This scans
the tracked text files for the three kinds of reference the project uses and checks each:

- a design document by name (`MODEL.md §3`, `MAVLINK.md`): it must exist under `docs/`;
- a repository path (`sim_bridge/sim/plant.py`, `missions/paper.yaml`, `docs/figures/x.png`);
- a Markdown link or image `[text](target)` in a Markdown file, relative to that file.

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
            if re.match(r"[a-z]+:", target) or target.startswith("#") or _is_pattern(target):
                continue
            resolved = (path.parent / target.split("#", 1)[0]).resolve()
            if not resolved.exists() or (ROOT not in resolved.parents and resolved != ROOT):
                missing.append(f"[link] {target}")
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
