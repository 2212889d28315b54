"""Copy the README's tour (the command block and the Python block after "## A short tour") into
docs/getting-started.md, between its ``<!-- tour: generated from README.md -->`` markers.

    python scripts/sync_tour.py          # rewrite docs/getting-started.md
    python scripts/sync_tour.py --check  # exit 1 if it differs (tests/test_outputs.py checks the same)
"""

from __future__ import annotations

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
BEGIN = "<!-- tour: generated from README.md by scripts/sync_tour.py; edit the README -->"
END = "<!-- /tour -->"


def readme_tour(readme: str) -> str:
    """The README tour: its first ```bash block and its first ```python block after "## A short tour",
    with the sentence between them."""
    start = readme.index("## A short tour")
    section = readme[start:]
    m = re.search(r"```bash\n.*?```\n\n.*?```python\n.*?```\n", section, re.S)
    if m is None:
        raise ValueError("README.md: no ```bash and ```python blocks after '## A short tour'")
    return m.group(0)


def generated(doc: str, tour: str) -> str:
    """``doc`` with the text between the markers replaced by ``tour``."""
    i, j = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    return doc[:i] + "\n\n" + tour + "\n" + doc[j:]


def main(argv) -> int:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    path = ROOT / "docs" / "getting-started.md"
    doc = path.read_text(encoding="utf-8")
    new = generated(doc, readme_tour(readme))
    if "--check" in argv:
        return 0 if new == doc else 1
    path.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
