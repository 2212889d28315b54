"""Reproduction tables for the notebooks: each headline number next to the seed's value, asserted.

A notebook ends with

```python
from reproduction import ReproductionTable, above, between, close, rel
table = ReproductionTable("D10 amplitude-driven instability")
table.add("θ RMS ratio 1° / 0.5°", ratio, above(3.0), paper="≈ 10 (Figs. 9, 21; figures only)",
          why="jump needs > 2× (the linear model gives exactly 2)", drift=0.2)
table.show()       # renders the table, then raises AssertionError if a row leaves its tolerance
```

`show()` displays a Markdown table (paper value, ours, difference, tolerance, why) and, in the same output,
the rows as JSON under the MIME type `MIME` — `tests/test_notebooks.py` reads them from the committed and
from a freshly executed notebook and compares the numbers (not the bytes). `drift` is the relative change
of a number allowed between the committed run (full size) and a reduced-size re-execution
(``JAXAERO_FAST=1``): small for deterministic numbers, wide for Monte Carlo statistics of short records, None
for round-off-level numbers (both runs must still pass the tolerance).
"""

from __future__ import annotations

import dataclasses
import math
import os

MIME = "application/vnd.jaxaero.reproduction+json"


@dataclasses.dataclass(frozen=True)
class Check:
    """A tolerance: |x − ref| ≤ tol (``close``), relative (``rel``), or a bound (``above``/``below``/``between``)."""

    kind: str
    a: float
    b: float = math.nan

    def passes(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.kind == "close":
            return abs(x - self.a) <= self.b
        if self.kind == "rel":
            return abs(x - self.a) <= self.b * abs(self.a)
        if self.kind == "above":
            return x > self.a
        if self.kind == "below":
            return x < self.a
        if self.kind == "between":
            return self.a <= x <= self.b
        raise ValueError(f"Check.kind: unknown kind {self.kind!r}")

    @property
    def reference(self) -> float | None:
        return self.a if self.kind in ("close", "rel") else None

    def describe(self) -> str:
        if self.kind == "close":
            return f"± {self.b:.3g}"
        if self.kind == "rel":
            return f"± {100 * self.b:.3g} %"
        if self.kind == "above":
            return f"> {self.a:.4g}"
        if self.kind == "below":
            return f"< {self.a:.4g}"
        return f"in [{self.a:.4g}, {self.b:.4g}]"


def close(ref: float, tol: float) -> Check:
    """|ours − ref| ≤ tol (absolute)."""
    return Check("close", float(ref), float(tol))


def rel(ref: float, frac: float) -> Check:
    """|ours − ref| ≤ frac·|ref|."""
    return Check("rel", float(ref), float(frac))


def above(bound: float) -> Check:
    return Check("above", float(bound))


def below(bound: float) -> Check:
    return Check("below", float(bound))


def between(lo: float, hi: float) -> Check:
    return Check("between", float(lo), float(hi))


def _fmt(x: float) -> str:
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:.4g}"
    return f"{x:.3e}"


class ReproductionTable:
    """Rows of (quantity, paper value, ours, tolerance, why); ``show()`` renders and asserts them."""

    def __init__(self, title: str):
        self.title = title
        self.rows: list[dict] = []

    def add(self, quantity: str, ours, check: Check, *, paper: str, why: str, unit: str = "",
            drift: float | None = 0.02) -> None:
        """One headline number. ``paper``: the seed's value as text (or "figures only: …"); ``check``: the
        tolerance the number must meet; ``why``: where the reference and the tolerance come from;
        ``drift``: allowed relative change between the committed and a reduced-size run (None: round-off-level
        numbers, where only the tolerance itself is compared)."""
        if any(r["quantity"] == quantity for r in self.rows):
            raise ValueError(f"quantity: duplicate row {quantity!r}")
        x = float(ours)
        ref = check.reference
        self.rows.append(dict(quantity=quantity, unit=unit, paper=paper, ours=x, kind=check.kind, a=check.a,
                              b=None if math.isnan(check.b) else check.b, tolerance=check.describe(),
                              difference=None if ref is None else x - ref, passed=check.passes(x), why=why,
                              drift=None if drift is None else float(drift)))

    def markdown(self) -> str:
        lines = [f"**Reproduction: {self.title}**", "",
                 "| quantity | paper | ours | difference | tolerance | pass | why |", "|---|---|---|---|---|---|---|"]
        esc = lambda s: str(s).replace("|", "\\|")
        for r in self.rows:
            unit = f" {r['unit']}" if r["unit"] else ""
            diff = "—" if r["difference"] is None else _fmt(r["difference"])
            lines.append(f"| {esc(r['quantity'])} | {esc(r['paper'])} | {_fmt(r['ours'])}{unit} | {diff} "
                         f"| {r['tolerance']} | {'✓' if r['passed'] else '✗'} | {esc(r['why'])} |")
        return "\n".join(lines)

    def payload(self) -> dict:
        return {"title": self.title, "fast": os.environ.get("JAXAERO_FAST") == "1", "rows": self.rows}

    def show(self) -> None:
        """Display the table (Markdown + JSON payload), then assert every row."""
        try:
            from IPython.display import display
            display({"text/markdown": self.markdown(), "text/plain": self.markdown(), MIME: self.payload()}, raw=True)
        except ImportError:  # plain Python: print it
            print(self.markdown())
        failed = [f"{r['quantity']}: ours {r['ours']:.6g}, tolerance {r['tolerance']}" for r in self.rows
                  if not r["passed"]]
        assert not failed, "reproduction drifted: " + "; ".join(failed)
