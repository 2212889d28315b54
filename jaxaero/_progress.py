"""Progress bars of long work (Monte Carlo ensembles, reliability sampling, fits) through tqdm.

A bar is drawn only when asked for (``enabled``) and when its stream is a terminal: ``--json`` output and
output piped to a file or another program stay clean.  Bars advance per chunk of work on the host (a
chunk of ensemble members, a block of Monte Carlo samples, an optimiser step), never inside a compiled
program's loop.
"""

from __future__ import annotations

import sys

__all__ = ["progress_bar", "wanted"]


def wanted(enabled: bool, stream=None) -> bool:
    """Whether a bar should be drawn: ``enabled`` and ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return bool(enabled) and bool(isatty and isatty())


def progress_bar(total: int, desc: str, enabled: bool, unit: str = "it", stream=None, force: bool = False):
    """A ``tqdm`` bar of ``total`` ``unit`` s on ``stream`` (default stderr), disabled unless
    :func:`wanted` (or ``force``, for tests).  Use as a context manager; ``bar.update(n)`` per chunk."""
    from tqdm.auto import tqdm

    stream = sys.stderr if stream is None else stream
    return tqdm(total=int(total), desc=desc, unit=unit, file=stream, leave=False, dynamic_ncols=True,
                disable=not (force or wanted(enabled, stream)))
