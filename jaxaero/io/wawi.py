"""Import a wawi model folder (the NTNU frequency-domain code's plain-text model files) as a jaxaero case.

wawi keeps a bridge model in a folder of JSON files; this reader takes the plain-text ones only:

* ``modal.json`` — ``m`` (modal masses), ``k`` (modal stiffnesses; f = √(k/m)/2π), optional ``c`` (modal
  dampings; ζ = c/(2√(km))) or ``xi`` (damping ratios), ``phi.full`` (the mode shapes: 6 rows per node in
  node order — x, y, z, r_x, r_y, r_z — by one column per mode);
* ``element.json`` — ``node_matrix`` (rows ``[node id, x, y, z]``, m) and ``element_matrix`` (``[element id,
  node 1, node 2]``);
* ``aero_sections.json`` — per section ``B`` and ``D`` (m), the static coefficients ``Cd, dCd`` (normalised by
  the depth D, as wawi does), ``Cl, dCl`` (by B), ``Cm, dCm`` (by B²), slopes per rad, and its ``elements``.

wawi's pickled aerodynamic-derivative functions (``*.pkl``) are **never loaded**: unpickling executes code
from the file.  Give the flutter derivatives as a table instead (``fd_table``: a CSV in the format of
``[aero.flutter_derivatives] kind = "table"``, copied next to the case).

Axes: wawi's local girder axes (x along the girder, y transverse horizontal, z up, r_x about x) map to
jaxaero's section DOFs as y → y, z → z, r_x → θ (nose-up); ``theta_sign = -1`` flips θ for a model whose r_x
is nose-down for the wind direction analysed.  The deck nodes are the nodes of the section's elements, in the
order of the node matrix; the span coordinate is the cumulative distance between consecutive deck nodes.
The drag coefficient and its slope are re-normalised to jaxaero's width B: C_D = Cd·D/B.
"""

from __future__ import annotations

import json
import math
import pathlib
import shutil

import numpy as np

from .save import write_toml

__all__ = ["import_wawi"]


def _read_json(folder: pathlib.Path, name: str, required=True):
    path = folder / name
    if not path.is_file():
        if required:
            raise ValueError(f"{folder}: {name} not found (a wawi model folder has modal.json, element.json, "
                             "aero_sections.json)")
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a JSON text file: {e}") from None


def _array(where, name, value, ndim):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {name} = {value!r}: expected numbers") from None
    if a.ndim != ndim or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: {name}: expected a finite {ndim}-D array, got shape {a.shape}")
    return a


def import_wawi(folder, out_dir, *, name: str | None = None, section: str | None = None, rho: float = 1.225,
                damping_ratio: float | None = None, fd_table=None, fd_convention: str = "scanlan-up",
                theta_sign: float = 1.0, overwrite: bool = False) -> pathlib.Path:
    """Write a jaxaero case (TOML + mode-shape CSV) from the wawi model ``folder`` into ``out_dir``; returns the
    TOML path.  ``section``: the aero section to take (default: the only one), ``damping_ratio``: used when
    modal.json gives no damping, ``fd_table``: a flutter-derivative CSV to copy in (``fd_convention`` its
    convention).  Errors name the file and the field."""
    folder, out = pathlib.Path(folder), pathlib.Path(out_dir)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder")
    modal = _read_json(folder, "modal.json")
    element = _read_json(folder, "element.json")
    aero = _read_json(folder, "aero_sections.json")
    pickles = sorted(p.name for p in folder.glob("*.pkl"))
    where = folder / "modal.json"
    m = _array(where, "m", modal.get("m"), 1)
    k = _array(where, "k", modal.get("k"), 1)
    if m.shape != k.shape or np.any(m <= 0) or np.any(k <= 0):
        raise ValueError(f"{where}: m and k: expected positive modal masses and stiffnesses, one per mode "
                         f"(got {m.size} and {k.size})")
    n_modes = m.size
    if "xi" in modal:
        zeta = _array(where, "xi", modal["xi"], 1)
    elif "c" in modal:
        zeta = _array(where, "c", modal["c"], 1) / (2 * np.sqrt(k * m))
    elif damping_ratio is not None:
        zeta = np.full(n_modes, float(damping_ratio))
    else:
        raise ValueError(f"{where}: no modal damping (c or xi): give damping_ratio (--damping-ratio)")
    if zeta.shape != (n_modes,) or np.any(zeta < 0):
        raise ValueError(f"{where}: damping: expected {n_modes} non-negative values, got {zeta.tolist()}")
    phi = _array(where, "phi.full", (modal.get("phi") or {}).get("full"), 2)
    nodes = _array(folder / "element.json", "node_matrix", element.get("node_matrix"), 2)
    elements = _array(folder / "element.json", "element_matrix", element.get("element_matrix"), 2)
    if phi.shape != (6 * nodes.shape[0], n_modes):
        raise ValueError(f"{where}: phi.full has shape {phi.shape}: expected (6 × {nodes.shape[0]} nodes, "
                         f"{n_modes} modes)")
    if not isinstance(aero, dict) or not aero:
        raise ValueError(f"{folder / 'aero_sections.json'}: expected one or more named sections")
    if section is None:
        if len(aero) != 1:
            raise ValueError(f"{folder / 'aero_sections.json'}: {len(aero)} sections ({', '.join(aero)}): choose one "
                             "with section (--section)")
        section = next(iter(aero))
    if section not in aero:
        raise ValueError(f"{folder / 'aero_sections.json'}: section {section!r} not found ({', '.join(aero)})")
    sec = aero[section]
    sw = f"{folder / 'aero_sections.json'}: [{section}]"
    try:
        B, D = float(sec["B"]), float(sec.get("D", sec["B"]))
        coef = {c: float(sec.get(c, 0.0)) for c in ("Cd", "dCd", "Cl", "dCl", "Cm", "dCm")}
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{sw}: {e}: expected B (m) and numeric Cd, dCd, Cl, dCl, Cm, dCm") from None
    if not (B > 0 and D > 0):
        raise ValueError(f"{sw}: B = {B}, D = {D}: must be > 0 (m)")
    el_ids = {int(e) for e in sec.get("elements", [])}
    rows = [e for e in elements if int(e[0]) in el_ids] if el_ids else list(elements)
    deck = sorted({int(n) for e in rows for n in e[1:3]}, key=lambda n: list(nodes[:, 0].astype(int)).index(n))
    index = {int(n): i for i, n in enumerate(nodes[:, 0].astype(int))}
    missing = [n for n in deck if n not in index]
    if missing:
        raise ValueError(f"{folder / 'element.json'}: elements name nodes {missing} that node_matrix lacks")
    sel = [index[n] for n in deck]
    xyz = nodes[sel, 1:4]
    x = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))])
    if np.any(np.diff(x) <= 0):
        raise ValueError(f"{folder / 'element.json'}: deck nodes {deck} repeat a position")
    shapes = phi.reshape(nodes.shape[0], 6, n_modes)[sel]  # (deck nodes, x y z rx ry rz, modes)
    f = np.sqrt(k / m) / (2 * math.pi)

    name = name or folder.name
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{name}.toml"
    if target.exists() and not overwrite:
        raise ValueError(f"import_wawi: {target} exists")
    modes_csv = f"{name}-modes.csv"
    header = ["x"] + [f"{c}{i + 1}" for i in range(n_modes) for c in ("y", "z", "theta")]
    lines = [f"# mode shapes imported from the wawi folder {folder.name} (modal.json phi.full; theta = "
             f"{'+' if theta_sign > 0 else '-'}r_x); x = distance along the deck nodes {deck}, m", ",".join(header)]
    for j in range(len(sel)):
        vals = [x[j]] + [v for i in range(n_modes) for v in (shapes[j, 1, i], shapes[j, 2, i],
                                                              theta_sign * shapes[j, 3, i])]
        lines.append(",".join(repr(float(v)) for v in vals))
    (out / modes_csv).write_text("\n".join(lines) + "\n", encoding="utf-8")
    data = {
        "case": {"name": name, "description": f"imported from the wawi model folder {folder.name} (section "
                 f"{section}, {n_modes} modes on {len(sel)} deck nodes)",
                 "source": f"wawi model folder {folder.name}: modal.json, element.json, aero_sections.json "
                 "(jaxaero.io.import_wawi)"},
        "deck": {"B": B, "rho": float(rho), "alpha0_deg": 0.0},
        "structure": {"kind": "modal", "modal_mass": m.tolist(), "frequency_hz": f.tolist(),
                      "damping_ratio": zeta.tolist(), "mode_shapes_file": modes_csv},
        "aero": {"static": {"kind": "linear",
                            "values": [coef["Cd"] * D / B, coef["Cl"], coef["Cm"]],
                            "slopes": [coef["dCd"] * D / B, coef["dCl"], coef["dCm"]]}},
        "model": {"name": "LQS"},
    }
    if fd_table is not None:
        src = pathlib.Path(fd_table)
        if not src.is_file():
            raise ValueError(f"import_wawi: fd_table = {str(src)!r}: not found")
        shutil.copyfile(src, out / src.name)
        data["aero"]["flutter_derivatives"] = {"kind": "table", "file": src.name, "convention": fd_convention}
    note = ""
    if pickles:
        note = (f"# wawi's pickled derivative functions ({', '.join(pickles)}) were NOT loaded (unpickling runs "
                "code from the file); give the flutter derivatives as a CSV table (--fd-table)\n")
    target.write_text(write_toml(data, f"# {name}: imported by jaxaero.io.import_wawi from {folder}\n" + note),
                      encoding="utf-8")
    return target
