"""The user's guide holds together: its relative links point at files (and headings) that exist, the README stays
short, and docs/architecture.md lists every module of the package."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ("README.md", "benchmarks/README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md")))
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The anchors of every heading of a Markdown file (outside code blocks)."""
    found, fenced = set(), False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (m := re.match(r"#{1,6} (.+)", line)):
            found.add(slug(m.group(1)))
    return found


def relative_links(md: str) -> list[str]:
    """The relative link targets of a Markdown file (web addresses and in-page anchors left out)."""
    text = re.sub(r"```.*?```", "", (ROOT / md).read_text(), flags=re.S)
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


def broken(md: str, target: str) -> str | None:
    """Why ``target`` (a link in ``md``) does not resolve, or None."""
    file, _, anchor = target.partition("#")
    path = (ROOT / md).parent / file
    if not path.exists():
        return f"{md}: {target}: no file {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"
    if anchor and path.suffix == ".md" and anchor not in anchors(path):
        return f"{md}: {target}: no heading #{anchor}"
    return None


@pytest.mark.parametrize("md", GUIDE)
def test_relative_links_resolve(md):
    bad = [why for t in relative_links(md) if (why := broken(md, t))]
    assert not bad, "\n".join(bad)


def test_broken_finds_a_missing_file_and_a_missing_heading():
    assert broken("README.md", "docs/no-such-page.md") is not None
    assert broken("README.md", "docs/results.md#no-such-heading") is not None
    assert broken("README.md", "docs/results.md#speed-history") is None


def test_slug_matches_github():
    assert slug("Online tests (Tables IV-VI), both protocols") == "online-tests-tables-iv-vi-both-protocols"
    assert slug("Data pipeline (`benchmarks/data.py`)") == "data-pipeline-benchmarksdatapy"


def test_readme_is_a_users_guide_of_at_most_200_lines():
    """A user's guide: at most 200 lines, and no issue numbers (the project's history lives in docs/)."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    assert re.search(r"\bissues? \d+", text, re.I) is None


def test_architecture_lists_every_module():
    listed = set(re.findall(r"^- `(jaxnav/[^`]+\.py)`", (ROOT / "docs/architecture.md").read_text(), re.M))
    modules = {str(p.relative_to(ROOT)) for p in (ROOT / "jaxnav").rglob("*.py")
               if p.name != "__init__.py" or p.parent.name == "jaxnav"}
    assert not modules - listed, f"modules missing from docs/architecture.md: {sorted(modules - listed)}"
