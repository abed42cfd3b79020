"""Every link in README.md and docs/*.md resolves: the file exists, and a #anchor names a heading of
that file (GitHub's anchors: lower case, punctuation dropped, spaces to hyphens, -1, -2 for repeats).
The README stays a page to read in five minutes, and no page carries clock times."""
from __future__ import annotations

import re
import unicodedata
import warnings
from pathlib import Path
from urllib.parse import unquote

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# Pages another branch is writing (layering: the authors'-code facts with their sources). A link to
# one is checked like any other once the file exists; until then it is reported, not failed.
PENDING = {REPO / "docs" / "authors-code.md"}

LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
CODE = re.compile(r"`[^`\n]*`")


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code (links there are not links)."""
    return CODE.sub("", FENCE.sub("", text))


def github_anchor(heading: str) -> str:
    text = CODE.sub(lambda m: m.group(0)[1:-1], heading.strip()).lower()
    kept = "".join(c for c in text if c in "- " or unicodedata.category(c)[0] in "LMN"
                   or unicodedata.category(c) == "Pc")
    return kept.replace(" ", "-")


def anchors(path: Path) -> set:
    seen: dict = {}
    out = set()
    for line in FENCE.sub("", path.read_text()).splitlines():
        m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = github_anchor(m.group(2))
        n = seen.get(slug, 0)
        out.add(slug if n == 0 else f"{slug}-{n}")
        seen[slug] = n + 1
    return out


def links(path: Path):
    for m in LINK.finditer(_prose(path.read_text())):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):     # http:, https:, mailto:
            continue
        yield target


def test_github_anchor_matches_githubs_rules():
    assert github_anchor("Table III in kinematic mode: the paper's own setting") == \
        "table-iii-in-kinematic-mode-the-papers-own-setting"
    assert github_anchor("Tray yaw (`yaw_gain`, default 2 s⁻¹; 0 = the paper's task set)") == \
        "tray-yaw-yaw_gain-default-2-s¹-0--the-papers-task-set"
    assert github_anchor("Controller (paper §V–VI, VIII)") == "controller-paper-vvi-viii"


def test_every_link_resolves():
    broken, pending = [], []
    for page in PAGES:
        for target in links(page):
            file_part, _, anchor = target.partition("#")
            dest = (page.parent / unquote(file_part)).resolve() if file_part else page
            where = f"{page.relative_to(REPO)}: ({target})"
            if not dest.exists():
                (pending if dest in PENDING else broken).append(where)
                continue
            if anchor and dest.suffix == ".md" and unquote(anchor) not in anchors(dest):
                broken.append(where + " names no heading there")
    if pending:
        warnings.warn(f"links to pages not written yet: {pending}")
    assert not broken, "\n".join(broken)


def test_the_readme_reads_in_five_minutes():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 320, len(lines)
    first = "\n".join(lines[:8])
    assert "bash install.sh && .venv/bin/python run_scenario.py" in first
    assert "bash install.sh --test && .venv/bin/python -m pytest -q" in first


def test_no_page_carries_clock_times_or_dates():
    """Measured records keep their numbers and commands; when they ran is git's to keep."""
    stamp = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b|\b[0-2]?\d:[0-5]\d(?:\s*[–-]\s*[0-2]?\d:[0-5]\d)?\b")
    found = [f"{p.relative_to(REPO)}:{i + 1}: {m.group(0)}" for p in PAGES
             for i, line in enumerate(p.read_text().splitlines()) for m in stamp.finditer(line)
             if not re.search(r"https?://\S*" + re.escape(m.group(0)), line)]
    assert not found, "\n".join(found[:20])


def test_no_page_cites_a_file_users_do_not_have():
    """'reference facts §N' named a file outside the repository; docs/authors-code.md replaces it."""
    found = [f"{p.relative_to(REPO)}:{i + 1}" for p in PAGES
             for i, line in enumerate(p.read_text().splitlines()) if re.search(r"facts §", line)]
    assert not found, found
