"""Writing a case back to a folder: :func:`save_case` (TOML + its data files) and :func:`write_toml`.

A case saved by :func:`save_case` loads again (:func:`jaxaero.io.load_case`) into the same case: the file's
own sections exactly as they were read (after any ``--set`` overrides), every data file it names (static
coefficients, flutter derivatives, mode shapes, admittance, wind records, skew points) copied next to it
byte for byte, and the ``[model]`` table rewritten from the case's model — its catalogue name and every
option at full float64 precision (``repr`` round trip).  So ``load_case(save_case(case, d))`` gives a force
model whose pytree leaves are bitwise equal to the original's, and the same numbers from every command.

What the package produces goes back into a case the same way: ``case.with_model(model=fitted)`` takes the
option values of a fitted or edited model (option names are the model's field names, so ``beta``,
``psi_threshold``, … are read off the model), ``case.with_model("MQS")`` switches the model, and
``save_case`` writes the result.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
import shutil

import numpy as np

__all__ = ["save_case", "write_toml", "toml_value", "data_files"]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_value(v) -> str:
    """One TOML value: floats by ``repr`` (exact round trip; ``inf``/``nan``), ints, bools, strings (JSON
    escapes are valid TOML), arrays (NumPy arrays and nested lists), inline tables."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise ValueError(f"write_toml: {v!r} ({type(v).__name__}) has no TOML form")


def _key(k) -> str:
    k = str(k)
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def write_toml(data: dict, header: str = "") -> str:
    """The TOML text of a nested dict (tables as ``[a.b]`` sections, lists of tables as ``[[a]]``)."""
    out = [header.rstrip() + "\n"] if header else []

    def emit(table: dict, prefix: tuple):
        scalars = [(k, v) for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)]
        subs = [(k, v) for k, v in table.items() if isinstance(v, dict)]
        arrays = [(k, v) for k, v in table.items() if _is_table_array(v)]
        if prefix and (scalars or not (subs or arrays)):
            out.append("[" + ".".join(map(_key, prefix)) + "]\n")
        for k, v in scalars:
            out.append(f"{_key(k)} = {toml_value(v)}\n")
        if prefix and (scalars or not (subs or arrays)):
            out.append("\n")
        for k, v in subs:
            emit(v, prefix + (k,))
        for k, v in arrays:
            for item in v:
                out.append("[[" + ".".join(map(_key, prefix + (k,))) + "]]\n")
                for kk, vv in item.items():
                    out.append(f"{_key(kk)} = {toml_value(vv)}\n")
                out.append("\n")

    top = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_table_array(v)}
    for k, v in top.items():
        out.append(f"{_key(k)} = {toml_value(v)}\n")
    emit({k: v for k, v in data.items() if k not in top}, ())
    return "".join(out)


def data_files(data: dict) -> list[str]:
    """Every data file a case's TOML names (the values of ``file`` and ``*_file`` keys, at any depth)."""
    found = []

    def walk(node):
        if isinstance(node, dict):
            for k, v in node.items():
                if (k == "file" or str(k).endswith("_file")) and isinstance(v, str):
                    found.append(v)
                else:
                    walk(v)
        elif isinstance(node, list):
            for x in node:
                walk(x)

    walk(data)
    return list(dict.fromkeys(found))


def _plain(v):
    """A validated option value as TOML data (arrays → nested lists of Python floats/ints)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items() if x is not None}
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def save_case(case, directory, *, name: str | None = None, overwrite: bool = False) -> pathlib.Path:
    """Write ``case`` (a :class:`jaxaero.io.Case` from :func:`~jaxaero.io.load_case`, possibly changed with
    :meth:`~jaxaero.io.Case.with_model`) into ``directory`` as ``NAME.toml`` plus its data files; returns
    the TOML path.  ``name``: the saved case's name (default: the case's).  An existing TOML is an error
    unless ``overwrite``.  Data files keep their relative names; files outside the case's folder are
    refused (a case and its data travel together)."""
    if case.data is None or case.path is None:
        raise ValueError(f"save_case: case {case.name!r} was not loaded from a file (no TOML data to write)")
    out = pathlib.Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    name = case.name if name is None else str(name)
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise ValueError(f"save_case: name = {name!r}: expected a plain file name")
    target = out / f"{name}.toml"
    if target.exists() and not overwrite:
        raise ValueError(f"save_case: {target} exists (pass overwrite=True to replace it)")
    data = json.loads(json.dumps(case.data, default=_plain))  # a deep copy of plain TOML data
    data.setdefault("case", {})["name"] = name
    model = {"name": case.model_name}
    model.update({k: _plain(v) for k, v in case.model_options.items() if v is not None})
    data["model"] = model
    if case.other_model_options:
        data["models"] = {k: {kk: _plain(vv) for kk, vv in v.items() if vv is not None}
                          for k, v in case.other_model_options.items()}
    base = case.path.parent.resolve()
    for rel in data_files(data):
        src = (base / rel).resolve()
        if base not in src.parents:
            raise ValueError(f"save_case: data file {rel!r} lies outside the case's folder {base}")
        dst = out / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src != dst.resolve():
            shutil.copyfile(src, dst)
    header = f"# {name}: written by jaxaero.io.save_case from {case.path.name}"
    target.write_text(write_toml(data, header), encoding="utf-8")
    return target
