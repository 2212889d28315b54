"""Where the data files named by a case file may be (issue #30, "case files stay in their folder").

A case file names its data files (``[structure] mode_shapes_file``, ``[aero.static] file``,
``[aero.flutter_derivatives] file``, ``[aero.admittance] file``, ``[wind] file``) by paths relative to the
case's own folder.  :func:`resolve_data_file` is the one place those names become paths:

* a name is looked up relative to the case's folder, then relative to each folder listed in the
  environment variable :data:`DATA_PATH_ENV` (``JAXAERO_DATA_PATH``, folders separated by ``os.pathsep``);
  the file found must lie inside one of those folders (symbolic links are followed before the check,
  so a link cannot lead outside either);
* an absolute path, or a ``..`` that leaves every allowed folder, is refused with a ``ValueError`` that
  names the path and the allowed folders (never the contents of any file);
* a file larger than :func:`max_data_bytes` (default :data:`DEFAULT_MAX_DATA_MB` MiB, or
  ``JAXAERO_MAX_DATA_MB``) is refused before it is read.

Case and data files are only ever parsed as TOML or CSV text: nothing is executed or unpickled.
:func:`read_toml` is the one reader of case files (a UTF-8 byte-order mark is accepted and dropped).
"""

from __future__ import annotations

import os
import pathlib

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

__all__ = ["DATA_PATH_ENV", "MAX_DATA_ENV", "DEFAULT_MAX_DATA_MB", "data_dirs", "max_data_bytes",
           "resolve_data_file", "check_file_size", "read_toml"]

#: Extra folders data files may be in (``os.pathsep``-separated).
DATA_PATH_ENV = "JAXAERO_DATA_PATH"
#: Size limit of a case or data file, in MiB.
MAX_DATA_ENV = "JAXAERO_MAX_DATA_MB"
#: Default size limit of one case or data file (MiB).
DEFAULT_MAX_DATA_MB = 256.0

_BOM = b"\xef\xbb\xbf"


def data_dirs(case_dir) -> list[pathlib.Path]:
    """The folders data files of a case in ``case_dir`` may be in: the case's own folder first, then
    every folder of ``$JAXAERO_DATA_PATH`` (resolved, symbolic links followed)."""
    dirs = [pathlib.Path(os.path.realpath(case_dir))]
    for d in os.environ.get(DATA_PATH_ENV, "").split(os.pathsep):
        if d.strip():
            dirs.append(pathlib.Path(os.path.realpath(os.path.expanduser(d.strip()))))
    return dirs


def max_data_bytes() -> float:
    """The size limit of one case or data file in bytes (``$JAXAERO_MAX_DATA_MB`` MiB, default
    :data:`DEFAULT_MAX_DATA_MB`; ``inf`` disables it)."""
    raw = os.environ.get(MAX_DATA_ENV, "").strip()
    if not raw:
        return DEFAULT_MAX_DATA_MB * 2**20
    try:
        mb = float(raw)
    except ValueError:
        raise ValueError(f"{MAX_DATA_ENV}={raw!r}: must be a number of MiB > 0 (inf: no limit)") from None
    if not mb > 0:
        raise ValueError(f"{MAX_DATA_ENV}={raw!r}: must be a number of MiB > 0 (inf: no limit)")
    return mb * 2**20


def check_file_size(path, where: str = "") -> None:
    """Refuse (``ValueError`` naming the file, its size and the limit) a file above :func:`max_data_bytes`,
    before anything of it is read."""
    limit = max_data_bytes()
    try:
        size = os.stat(path).st_size
    except OSError:
        return  # a missing file is reported by the reader, with its own message
    if size > limit:
        head = f"{where}: " if where else ""
        raise ValueError(f"{head}{str(path)!r} is {size} bytes ({size / 2**20:.3g} MiB), larger than the limit of "
                         f"{limit / 2**20:g} MiB for a case or data file (raise it with {MAX_DATA_ENV})")


def _inside(p: pathlib.Path, d: pathlib.Path) -> bool:
    try:
        p.relative_to(d)
        return True
    except ValueError:
        return False


def resolve_data_file(case_dir, name, where: str) -> pathlib.Path:
    """The path of the data file ``name`` of a case in ``case_dir`` (module docstring): inside the case's
    folder or a folder of ``$JAXAERO_DATA_PATH``, at most :func:`max_data_bytes` big.  ``where`` (e.g.
    ``"case.toml [aero.static] file"``) starts every message.  Raises ``ValueError``."""
    text = os.fspath(name)
    dirs = data_dirs(case_dir)
    allowed = ", ".join(repr(str(d)) for d in dirs)
    hint = (f"data files must be inside the case's folder or a folder listed in {DATA_PATH_ENV} "
            f"(allowed: {allowed})")
    if text.strip() == "":
        raise ValueError(f"{where} = {text!r}: an empty file name")
    if "\x00" in text:
        raise ValueError(f"{where} = {text!r}: a file name cannot contain a NUL character")
    raw = pathlib.Path(text)
    if raw.is_absolute() or raw.drive or raw.anchor:
        raise ValueError(f"{where} = {text!r}: absolute paths are refused; {hint}")
    found = None
    for d in dirs:  # relative to the case's folder first, then to each folder of the data path
        cand = pathlib.Path(os.path.realpath(d / raw))
        if not any(_inside(cand, a) for a in dirs):
            continue
        if found is None:
            found = cand
        if cand.exists():
            found = cand
            break
    if found is None:
        raise ValueError(f"{where} = {text!r}: leaves the allowed folders; {hint}")
    check_file_size(found, f"{where} = {text!r}")
    return found


def read_toml(path, where: str = "") -> dict:
    """Parse the TOML file ``path`` (size-checked first, :func:`check_file_size`; a UTF-8 byte-order mark is
    dropped).  Raises ``tomllib.TOMLDecodeError``, ``UnicodeDecodeError`` or ``OSError`` like
    ``tomllib.load``, and ``ValueError`` for a file over the size limit."""
    check_file_size(path, where or pathlib.Path(path).name)
    with open(path, "rb") as fh:
        data = fh.read()
    if data.startswith(_BOM):  # Windows editors save UTF-8 with a BOM; TOML itself does not allow one
        data = data[len(_BOM):]
    return tomllib.loads(data.decode("utf-8"))
