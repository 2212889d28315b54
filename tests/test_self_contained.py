"""The repository is self-contained: it cites no file it does not hold.

* no tracked file mentions the two design/reference notes the project was started from (they were never part
  of the repository; their content lives in ``docs/concepts/design.md`` and ``docs/reference-values.md``);
* every ``docs/….md`` page cited anywhere in the tracked files exists, and so does the ``#anchor`` a citation
  names (an explicit ``{#id}`` or the id the Markdown ``toc`` extension gives a heading);
* both pages are in the documentation site's navigation.

The forbidden names are built from pieces, so this file does not match itself.
"""

from __future__ import annotations

import pathlib
import re
import subprocess
import unicodedata

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent

# the names, in pieces: the file names with their extension, and the bare token the old comments used
_MD = "." + "md"
FORBIDDEN = ("DESIGN" + _MD, "REFERENCE" + "_CASES" + _MD, "REFERENCE" + "_CASES")

CITATION = re.compile(r"docs/[\w./-]+?\.md(?:#[\w-]+)?")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".ipynb", ".yml", ".yaml", ".cfg", ".txt", ".csv", ".json", ""}


def _tracked_files() -> list[pathlib.Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout (git ls-files unavailable)")
    files = [ROOT / p for p in out.decode().split("\0") if p]
    return [p for p in files if p.is_file() and not p.is_symlink()]


def _text_files():
    for p in _tracked_files():
        if p.suffix in TEXT_SUFFIXES:
            yield p, p.read_text(encoding="utf-8", errors="replace")


def test_no_tracked_file_mentions_the_notes_outside_the_repository():
    hits = []
    for p in _tracked_files():
        data = p.read_bytes()
        for name in FORBIDDEN:
            if name.encode() in data:
                n = data.count(name.encode())
                hits.append(f"{p.relative_to(ROOT)}: {name} ×{n}")
    assert not hits, ("cite docs/concepts/design.md, docs/reference-values.md or the paper instead:\n  "
                      + "\n  ".join(hits))


def _slug(text: str) -> str:
    """The id Python-Markdown's ``toc`` extension gives a heading (its default ``slugify``)."""
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def anchors(markdown: str) -> set[str]:
    """Every heading id of a Markdown page: explicit ``{#id}`` attributes and the slugs of the others."""
    out = set()
    in_code = False
    for line in markdown.splitlines():
        if line.startswith("```"):
            in_code = not in_code
            continue
        m = re.match(r"#{1,6}\s+(.*?)\s*$", line)
        if in_code or not m:
            continue
        title = m.group(1)
        explicit = re.search(r"\{#([\w-]+)\}\s*$", title)
        out.add(explicit.group(1) if explicit else _slug(title))
    return out


def test_anchor_ids_follow_the_toc_extension():
    page = "# Title\n\n## IABSE 1.1a, flutter {#iabse-1-1a-flutter}\n\n## Sign conventions (one set)\n" \
           "```text\n## not a heading\n```\n"
    assert anchors(page) == {"title", "iabse-1-1a-flutter", "sign-conventions-one-set"}


def test_every_cited_docs_page_and_anchor_exists():
    citations: dict[str, set[str]] = {}
    for p, text in _text_files():
        for c in CITATION.findall(text):
            citations.setdefault(c, set()).add(str(p.relative_to(ROOT)))
    assert any(c.startswith("docs/reference-values.md#") for c in citations)  # the citations are found at all
    missing = []
    pages: dict[str, set[str]] = {}
    for c, where in sorted(citations.items()):
        path, _, anchor = c.partition("#")
        page = ROOT / path
        if not page.is_file():
            missing.append(f"{c} (no such page; cited in {', '.join(sorted(where))})")
            continue
        if anchor:
            ids = pages.setdefault(path, anchors(page.read_text(encoding="utf-8")))
            if anchor not in ids:
                missing.append(f"{c} (no such anchor; cited in {', '.join(sorted(where))})")
    assert not missing, "citations of pages or anchors that do not exist:\n  " + "\n  ".join(missing)


def test_the_design_and_reference_pages_are_in_the_site_navigation():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8").split("\nnav:", 1)[1]
    for page in ("concepts/design.md", "reference-values.md"):
        assert (ROOT / "docs" / page).is_file() and f": {page}" in nav
