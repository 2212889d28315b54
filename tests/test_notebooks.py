"""The notebooks: committed with outputs and an asserted reproduction table, and in sync with the code.

* fast (default run): every committed notebook in notebooks/ was executed (no cell without output count, no
  error output), carries figures, is small, and ends in one reproduction table
  (``notebooks/reproduction.py``) whose every row passes — the pass flags are recomputed here from the stored
  numbers and tolerances, so a hand-edited table cannot pass;
* slow (``pytest -m slow``): every notebook re-executed at reduced size (``JAXAERO_FAST=1``, no figures) by
  ``scripts/run_notebooks.py``'s executor — its own assertions must hold (a failing cell fails the test) and
  its asserted numbers must match the committed ones within each row's stated ``drift`` (the relative change
  allowed between the committed, full-size run and the reduced one). Numbers, not bytes, are compared.
"""

import importlib.util
import math
import pathlib
import sys

import nbformat
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
IDS = [p.stem for p in NOTEBOOKS]
MAX_BYTES = 1_500_000          # a committed notebook with its figures stays reviewable


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module          # dataclasses resolve their module through sys.modules
    spec.loader.exec_module(module)
    return module


reproduction = _load("_notebook_reproduction", ROOT / "notebooks" / "reproduction.py")


def tables(nb):
    """The reproduction payloads displayed by the notebook (``ReproductionTable.show``)."""
    return [o["data"][reproduction.MIME] for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if reproduction.MIME in o.get("data", {})]


def errors(nb):
    return [f"{o.get('ename')}: {o.get('evalue')}" for c in nb.cells if c.cell_type == "code"
            for o in c.get("outputs", []) if o.get("output_type") == "error"]


def test_notebooks_found():
    # the seven reproductions of issue #18 plus any added since
    assert len(NOTEBOOKS) >= 7, NOTEBOOKS


def test_reproduction_checks():
    # the tolerance logic itself: each kind accepts and rejects, NaN never passes
    R = reproduction
    assert R.close(2.0, 0.1).passes(2.05) and not R.close(2.0, 0.1).passes(2.2)
    assert R.rel(10.0, 0.1).passes(10.9) and not R.rel(10.0, 0.1).passes(11.1)
    assert R.above(1.0).passes(1.5) and not R.above(1.0).passes(1.0)
    assert R.below(0.0).passes(-1.0) and not R.below(0.0).passes(0.0)
    assert R.between(1.0, 2.0).passes(1.0) and not R.between(1.0, 2.0).passes(2.5)
    assert not R.close(0.0, 1.0).passes(math.nan)
    t = R.ReproductionTable("t")
    t.add("x", 3.0, R.close(2.0, 0.5), paper="2", why="test")
    with pytest.raises(AssertionError, match="x: ours 3"):
        t.show()
    with pytest.raises(ValueError, match="duplicate"):
        t.add("x", 2.0, R.close(2.0, 0.5), paper="2", why="test")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_committed_notebook_is_executed_and_reproduces(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code" and c.source.strip()]
    unexecuted = [c.source.splitlines()[0] for c in code if c.get("execution_count") is None]
    assert not unexecuted, f"{path.name}: cells without outputs (run scripts/run_notebooks.py): {unexecuted[:3]}"
    assert not errors(nb), errors(nb)
    n_png = sum("image/png" in o.get("data", {}) for c in code for o in c.get("outputs", []))
    assert n_png >= 1, f"{path.name}: no figure in the committed outputs"
    assert path.stat().st_size < MAX_BYTES, f"{path.name}: {path.stat().st_size} bytes (lower the figure dpi)"
    found = tables(nb)
    assert len(found) == 1, f"{path.name}: {len(found)} reproduction tables (expected 1, the last cell)"
    rows = found[0]["rows"]
    assert rows, f"{path.name}: empty reproduction table"
    for r in rows:
        check = reproduction.Check(r["kind"], r["a"], math.nan if r["b"] is None else r["b"])
        assert check.passes(r["ours"]) and r["passed"], f"{path.name}: {r['quantity']}: {r['ours']} {r['tolerance']}"


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_reexecutes_and_matches_committed_numbers(path):
    # slow: each notebook takes 0.5–5 min at reduced size on 2 cores
    run_notebooks = _load("_run_notebooks", ROOT / "scripts" / "run_notebooks.py")
    committed = tables(nbformat.read(path, as_version=4))
    nb, error = run_notebooks.execute(path, fast=True, inline_figures=False, timeout=1800)
    assert error is None, f"{path.name}:\n{str(error)[-4000:]}"
    fresh = tables(nb)
    assert len(fresh) == 1 and len(committed) == 1
    old = {r["quantity"]: r for r in committed[0]["rows"]}
    new = {r["quantity"]: r for r in fresh[0]["rows"]}
    assert old.keys() == new.keys(), f"{path.name}: rows changed: {sorted(old.keys() ^ new.keys())}"
    stale = []
    for name, r in new.items():
        assert r["passed"], f"{name}: {r['ours']} {r['tolerance']}"
        drift = old[name]["drift"]
        if drift is None:       # round-off-level numbers: passing the tolerance is the check
            continue
        a, b = old[name]["ours"], r["ours"]
        if abs(a - b) > drift * max(abs(a), abs(b)) + 1e-12:
            stale.append(f"{name}: committed {a:.6g}, re-executed {b:.6g} (drift allowed {drift:g})")
    assert not stale, f"{path.name}: committed outputs out of sync (rerun scripts/run_notebooks.py): {stale}"
