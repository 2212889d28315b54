"""Execute the notebooks and write their outputs in place (the committed, rendered versions).

    python scripts/run_notebooks.py                 # every notebook, full size, outputs written in place
    python scripts/run_notebooks.py --fast          # reduced size (JAXAERO_FAST=1), as the CI check runs them
    python scripts/run_notebooks.py diana2010_hysteresis kavrakov2017_models --out /tmp/nb   # some, elsewhere

One notebook at a time, each in a fresh kernel (cwd = notebooks/, so `reproduction.py` imports), figures as
PNG at 72 dpi, no timing metadata. Each notebook ends in an asserted reproduction table
(`notebooks/reproduction.py`): a number outside its tolerance fails the run and the notebook is *not*
written in place (exit status 1; with ``--out`` the failed run is kept as ``NAME.failed.ipynb``).
`tests/test_notebooks.py` re-executes at reduced size and compares the asserted numbers with the committed
ones.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import nbclient
import nbformat

ROOT = pathlib.Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
DPI = 72   # inline figures: modest resolution keeps the committed notebooks small


def execute(path: pathlib.Path, *, fast: bool, timeout: int = 3600, inline_figures: bool = True):
    """Execute one notebook in a fresh kernel; return ``(notebook, error)`` — the executed notebook (up to
    the failing cell) and the ``CellExecutionError`` or None."""
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
            cell.metadata.pop("execution", None)
    env_before = {k: os.environ.get(k) for k in ("JAXAERO_FAST", "MPLBACKEND")}
    os.environ["JAXAERO_FAST"] = "1" if fast else "0"
    if inline_figures:
        os.environ.pop("MPLBACKEND", None)      # the kernel's inline backend: figures become PNG outputs
    else:
        os.environ["MPLBACKEND"] = "Agg"        # no figure outputs (the CI check compares numbers only)
    try:
        client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                                         extra_arguments=[f"--InlineBackend.rc={{'figure.dpi': {DPI}}}"],
                                         resources={"metadata": {"path": str(path.parent)}})
        try:
            client.execute()
        except nbclient.exceptions.CellExecutionError as e:
            return nb, e
    finally:
        for k, v in env_before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb, None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="*", help="notebook stems (default: all in notebooks/)")
    p.add_argument("--fast", action="store_true", help="reduced size (JAXAERO_FAST=1)")
    p.add_argument("--out", type=pathlib.Path, default=None, help="write here instead of in place")
    p.add_argument("--timeout", type=int, default=3600, help="per-cell timeout (s)")
    args = p.parse_args(argv)
    paths = [NOTEBOOKS / f"{n.removesuffix('.ipynb')}.ipynb" for n in args.names] or sorted(NOTEBOOKS.glob("*.ipynb"))
    missing = [str(q) for q in paths if not q.exists()]
    if missing:
        p.error(f"no such notebook: {', '.join(missing)}")
    failed = []
    for path in paths:
        t0 = time.perf_counter()
        nb, error = execute(path, fast=args.fast, timeout=args.timeout)
        out = path if args.out is None else args.out / path.name
        if error is not None:
            failed.append(path.stem)
            print(f"FAILED {path.stem} ({time.perf_counter() - t0:.0f} s):\n{str(error)[-3000:]}", file=sys.stderr)
            if args.out is None:
                continue            # never overwrite a committed notebook with a failing run
            out = out.with_suffix(".failed.ipynb")
        out.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, out)
        size = out.stat().st_size / 1024
        print(f"{path.stem}: {time.perf_counter() - t0:.0f} s, {size:.0f} KiB -> {out}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
