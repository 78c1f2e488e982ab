"""The README stays short, and every relative link in it and in docs/*.md leads somewhere."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
README_MAX_BYTES = 15_000

# [text](target) or [text](target "title"); images ![alt](target) match too.
LINK = re.compile(r"\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"`[^`\n]*`")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)


def links(text: str) -> list[str]:
    """The link targets of a markdown text, outside code blocks and code spans."""
    text = CODE_SPAN.sub("", FENCE.sub("", text))
    return LINK.findall(text)


def anchors(text: str) -> set[str]:
    """The heading anchors GitHub makes: lower case, punctuation dropped, spaces to '-'."""
    found = set()
    for title in HEADING.findall(FENCE.sub("", text)):
        title = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", title).strip().lower()
        found.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return found


def is_relative(target: str) -> bool:
    return not re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE) and not target.startswith("//")


def test_the_readme_is_at_most_15_kb():
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes; the limit is {README_MAX_BYTES}"


def test_the_link_finder_skips_code_and_urls_and_reads_anchors():
    text = 'See [a](docs/a.md#part) and [b](https://x.org) `[c](no.md)`\n```\n[d](no.md)\n```\n'
    assert links(text) == ["docs/a.md#part", "https://x.org"]
    assert [t for t in links(text) if is_relative(t)] == ["docs/a.md#part"]
    assert anchors("# Title\n## The model: in brief (H1-H4)\n") == {"title", "the-model-in-brief-h1-h4"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves_to_a_file_or_folder_in_the_repo(page):
    text = page.read_text(encoding="utf-8")
    broken = []
    for target in links(text):
        if not is_relative(target):
            continue
        path_part, _, fragment = target.partition("#")
        path = (page.parent / path_part).resolve() if path_part else page
        if not path.exists() or REPO not in (path, *path.parents):
            broken.append(f"{target} (no {path_part} in the repo)")
        elif fragment and path.suffix == ".md" and fragment not in anchors(path.read_text(encoding="utf-8")):
            broken.append(f"{target} (no heading #{fragment} in {path.name})")
    assert not broken, f"{page.relative_to(REPO)}: broken links: {', '.join(broken)}"


def test_the_readme_links_the_moved_research_record():
    targets = {t.partition("#")[0] for t in links(README.read_text(encoding="utf-8"))}
    assert {"docs/experiment.md", "docs/speed.md", "docs/subject.md"} <= targets
