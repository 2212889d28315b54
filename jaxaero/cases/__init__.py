"""Embedded reference cases: plain TOML + CSV data files, loaded with :func:`jaxaero.io.load_case`.

Each ``<name>.toml`` cites its source in ``[case] source``; CSV tables sit beside it and carry their
provenance in ``#`` comment lines.  The file format is documented in :mod:`jaxaero.io`.  This package
is part of the app layer (data files plus two conveniences); the core never imports it.

    >>> from jaxaero.io import list_cases, load_case
    >>> case = load_case("iabse-1.1a")
    >>> result = case.run(duration=20.0)
"""

from ..io import list_cases, load_case

__all__ = ["list_cases", "load"]


def load(name):
    """Load the embedded case ``name`` (see :func:`jaxaero.io.load_case`)."""
    return load_case(name)
