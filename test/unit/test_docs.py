"""The docs stand alone: every relative link and image in README.md and docs/*.md resolves inside the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
# [text](target) and ![alt](target), target up to whitespace or ")"; optional "title"
_MD_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML_REF = re.compile(r"""<(?:img|a|source)\b[^>]*?\b(?:src|href|srcset)\s*=\s*["']([^"']+)["']""", re.I)
_REF_DEF = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)", re.M)
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$", re.M)
_EXTERNAL = ("http://", "https://", "mailto:")


def _prose(text: str) -> str:
    """The page without fenced code blocks and inline code (links there are not links)."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def _targets(text: str) -> list[str]:
    prose = _prose(text)
    return _MD_LINK.findall(prose) + _HTML_REF.findall(prose) + _REF_DEF.findall(prose)


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"<[^>]+>", "", heading)
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # link text only
    text = text.strip().lower()
    text = "".join(ch for ch in text if ch.isalnum() or ch in " -_")
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out: set[str] = set()
    for _, title in _HEADING.findall(_FENCE.sub("", path.read_text(encoding="utf-8"))):
        base = _slug(title)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def _id(path: Path) -> str:
    return str(path.relative_to(ROOT))


def test_pages_exist() -> None:
    names = {p.name for p in PAGES}
    for page in (
        "README.md",
        "architecture.md",
        "model.md",
        "toolchain.md",
        "validation.md",
        "DEVELOPING.md",
    ):
        assert page in names, page


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_links_resolve_inside_the_repository(page: Path) -> None:
    problems = []
    for target in _targets(page.read_text(encoding="utf-8")):
        if target.startswith(_EXTERNAL):
            continue
        if target.startswith(("/", "file:", "~")) or re.match(r"^[A-Za-z]:[\\/]", target):
            problems.append(f"{target}: absolute path")
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page.resolve()
        if not dest.is_relative_to(ROOT):
            problems.append(f"{target}: points outside the repository")
            continue
        if not dest.exists():
            problems.append(f"{target}: {dest.relative_to(ROOT)} does not exist")
            continue
        if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            problems.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not problems, f"{_id(page)}: " + "; ".join(problems)


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_nothing_points_outside(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    for bad in ("../shared", "/work/", "shared/spec", "shared/seeds"):
        assert bad not in text, f"{_id(page)} mentions {bad!r}"


def test_readme_has_a_picture_and_the_entry_links() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    images = [t for t in _MD_LINK.findall(_prose(text)) if t.endswith((".svg", ".png"))]
    assert images, "README.md shows no picture"
    for page in ("docs/architecture.md", "docs/model.md", "docs/toolchain.md", "docs/validation.md"):
        assert f"]({page})" in text, page


def test_every_figure_has_its_source() -> None:
    figures = ROOT / "docs" / "figures"
    images = sorted(figures.glob("*.svg")) + sorted(figures.glob("*.png"))
    assert {p.stem for p in images} >= {"layers", "lockstep"}
    for img in images:
        assert img.with_suffix(".dot").exists(), f"{img.name} has no .dot source"


def test_readme_cli_table_lists_every_command() -> None:
    import argparse

    from regen_suspension.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    missing = []
    for name, cmd_parser in sub.choices.items():
        nested = [a for a in cmd_parser._actions if isinstance(a, argparse._SubParsersAction)]
        words = [f"{name} {child}" for a in nested for child in a.choices] or [name]
        for w in words:
            if not re.search(rf"^\| `{re.escape(w)}\b", text, re.M):
                missing.append(w)
    assert not missing, f"README CLI table lacks {missing}"
