"""Case-file sections for buffeting: ``[turbulence]``, ``[aero.admittance]``, ``[aero.self_excited]``
and the node coordinates of span models.

``[turbulence]`` — the turbulent wind of frequency-domain and Monte Carlo buffeting
(:mod:`jaxaero.wind.spectra`, :mod:`jaxaero.wind.coherence`).  Keys:

    ``U`` (m/s, > 0) **or** ``speeds = [U1, U2, …]`` (m/s, > 0): the mean speed(s) of ``jaxaero buffet``
        (``--speeds`` overrides them);
    ``spectrum``: the default spectrum kind of the components, ``"von-karman"`` | ``"n400"`` |
        ``"kaimal"`` (:data:`SPECTRUM_KINDS`);
    one table per component, ``[turbulence.u]``, ``[turbulence.v]``, ``[turbulence.w]``, **all three
    required** (nothing is assumed about the wind), each with

        ``intensity`` I = σ/U (≥ 0; 0 switches an unused component off, and then no other key is needed);
        ``spectrum`` (optional, overrides the default kind for this component);
        ``length_scale`` L (m, > 0; von Kármán and N400), ``A`` (N400 only; default C22 Table 1:
        6.8 for u, 9.4 for v and w), ``height`` z above ground (m, > 0; Kaimal only);
        ``decay``: coherence decay coefficient(s) of the exponential (Davenport) co-coherence,
        a number C (``exp(−C f |Δ|/U)``, Davenport 1961) or ``[C_x, C_y, C_z]`` per direction of the
        separation in wind axes (``exp(−sqrt(Σ_j (C_j f Δ_j/U)²))``, C22 eq. 2a; for a straight deck
        normal to the wind only C_y acts).  Required for span models (more than one node) when
        I > 0; ignored for a section.

``[aero.admittance]`` — the aerodynamic admittance χ multiplying the quasi-steady buffeting forces
(:mod:`jaxaero.buffeting`).  ``kind`` (required):

    ``"unit"`` (quasi-steady, χ = 1); ``"sears"`` (Sears function, complex); ``"davenport"``
    (Davenport's expression D read as |χ|²: χ = sqrt(D)); ``"davenport-amplitude"`` or its alias
    ``"iabse"`` (D multiplies the force amplitudes, force spectrum ∝ D²: IABSE TG3.1 benchmark);
    ``forces`` (letters of ``"DLM"``, the force rows the admittance applies to; default ``"LM"`` for
    Sears, ``"DLM"`` otherwise).  Sources of the two Davenport readings: :mod:`jaxaero.aero.admittance`.

    ``"table"``: measured complex χ per force and gust component, ``file`` = CSV with the column
    named by ``x`` and, per (force F ∈ D, L, M; component c ∈ u, v, w) given, the columns ``Fc_re`` and
    ``Fc_im`` (``convention = "amplitude"``: complex χ) or ``Fc`` (``convention = "squared"``: |χ|² ≥ 0,
    applied as χ = sqrt(|χ|²), phase zero).  Force/component pairs without columns are quasi-steady
    (χ = 1) — the CLI lists which pairs the table gives.  Further keys: ``x`` (required) = ``"K"``
    (K = Bω/U) | ``"fhat"`` (f̂ = fB/U) | ``"k"`` (Sears' k = ωB/(2U)); ``convention`` (required) =
    ``"amplitude"`` | ``"squared"``; ``time_dependence`` (required for ``"amplitude"``) =
    ``"exp(+iwt)"`` (the library's: F = Re(χ … e^{iωt})) | ``"exp(-iwt)"`` (values conjugated on read);
    ``extrapolation`` (``"error"`` default, ``"clamp"``, ``"linear"``).

``[aero.self_excited]`` — which self-excited forces the frequency-domain buffeting uses: ``kind`` =
``"model"`` (the motion terms of the case's force model; also the default when the section is absent)
| ``"fd"`` (the case's flutter derivatives, p-k stability check) | ``"none"``.

Span models (``[structure] kind = "modal"`` with ``mode_shapes_file``) keep the CSV's ``x`` column as
the node coordinates (:func:`node_coordinates`), used for spanwise coherence and in the per-node output.
"""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np

from .._tables import read_csv_columns
from ..aero import EXTRAPOLATION_POLICIES
from ..aero.admittance import TabulatedAdmittance
from ..buffeting import ADMITTANCE_NAMES, TabulatedAdmittanceModel, admittance_from_name
from ..wind import DavenportCoherence, ExponentialCoherence, KaimalSpectrum, N400Spectrum, VonKarmanSpectrum
from ..wind.spectra import ComponentSpectra
from .paths import resolve_data_file
from .schema import Section, did_you_mean, wrap

__all__ = [
    "SPECTRUM_KINDS",
    "ADMITTANCE_KINDS",
    "SELF_EXCITED_KINDS",
    "ComponentSpec",
    "TurbulenceSpec",
    "AdmittanceSpec",
    "load_turbulence",
    "load_admittance",
    "load_self_excited",
    "node_coordinates",
]

SPECTRUM_KINDS = ("von-karman", "n400", "kaimal")
ADMITTANCE_KINDS = (*ADMITTANCE_NAMES, "table")
SELF_EXCITED_KINDS = ("model", "fd", "none")
COMPONENTS = ("u", "v", "w")
_N400_A = {"u": 6.8, "v": 9.4, "w": 9.4}  # C22 Table 1


@dataclasses.dataclass(frozen=True)
class ComponentSpec:
    """One turbulence component: spectrum ``kind``, ``intensity`` (–), ``length_scale`` (m or None),
    ``A`` (N400), ``height`` (m, Kaimal), ``decay`` (3,) per direction (X_u, Y_v, Z_w) or None."""

    kind: str
    intensity: float
    length_scale: float | None = None
    A: float | None = None
    height: float | None = None
    decay: tuple | None = None


@dataclasses.dataclass(frozen=True)
class TurbulenceSpec:
    """A case's ``[turbulence]``: ``speeds`` (tuple of m/s or None), ``components`` (three
    :class:`ComponentSpec` for u, v, w), ``isotropic_decay`` (True when every decay was one number)."""

    speeds: tuple | None
    components: tuple
    isotropic_decay: bool = True

    def with_overrides(self, intensity=None, length_scale=None, decay=None, spectrum=None) -> "TurbulenceSpec":
        """A copy with (I_u, I_v, I_w), (L_u, L_v, L_w), one decay coefficient C for every component and
        direction, or one spectrum kind replaced (the CLI flags)."""
        comps = []
        for i, c in enumerate(self.components):
            kw = {}
            if intensity is not None:
                kw["intensity"] = float(intensity[i])
            if length_scale is not None:
                kw["length_scale"] = float(length_scale[i])
            if decay is not None:
                kw["decay"] = (float(decay),) * 3
            if spectrum is not None:
                kw["kind"] = spectrum
            comps.append(dataclasses.replace(c, **kw))
        iso = self.isotropic_decay if decay is None else True
        return dataclasses.replace(self, components=tuple(comps), isotropic_decay=iso)

    @property
    def intensity(self) -> tuple:
        return tuple(c.intensity for c in self.components)

    @property
    def active(self) -> tuple:
        """Names of the components with I > 0."""
        return tuple(n for n, c in zip(COMPONENTS, self.components) if c.intensity > 0)

    def check(self, where: str, n_nodes: int) -> None:
        """Every active component has what its spectrum needs (and a decay on a span model)."""
        for n, c in zip(COMPONENTS, self.components):
            if c.intensity == 0:
                continue
            if c.kind in ("von-karman", "n400") and c.length_scale is None:
                raise ValueError(f"{where}: turbulence component {n!r} ({c.kind}, I = {c.intensity}): "
                                 "length_scale is missing (give it in [turbulence." + n + "] or --length-scale)")
            if c.kind == "kaimal" and c.height is None:
                raise ValueError(f"{where}: turbulence component {n!r} (kaimal): height is missing")
            if n_nodes > 1 and c.decay is None:
                raise ValueError(f"{where}: turbulence component {n!r}: coherence decay is missing for a span "
                                 f"model with {n_nodes} nodes (give decay in [turbulence.{n}] or --coherence)")

    def spectrum(self):
        """The :class:`jaxaero.wind.spectra.AbstractSpectrum` of the three components."""
        kinds = {c.kind for c in self.components}
        I = [c.intensity for c in self.components]
        L = [c.length_scale if c.length_scale is not None else 1.0 for c in self.components]  # unused if I = 0
        if kinds == {"von-karman"}:
            return VonKarmanSpectrum(I, L)
        if kinds == {"n400"}:
            A = [c.A if c.A is not None else _N400_A[n] for n, c in zip(COMPONENTS, self.components)]
            return N400Spectrum(I, L, A)
        parts = []
        for i, (n, c) in enumerate(zip(COMPONENTS, self.components)):
            Ii = [0.0, 0.0, 0.0]
            Ii[i] = c.intensity
            if c.kind == "von-karman":
                parts.append(VonKarmanSpectrum(Ii, L[i]))
            elif c.kind == "n400":
                parts.append(N400Spectrum(Ii, L[i], c.A if c.A is not None else _N400_A[n]))
            else:
                parts.append(KaimalSpectrum(Ii, c.height if c.height is not None else 1.0))
        return ComponentSpectra(parts)

    def coherence(self):
        """Davenport coherence (one decay per component) or, with per-direction decays, the exponential
        model of C22 eq. 2a; components without a decay get 0 (unused: they have I = 0 or one node)."""
        rows = [c.decay if c.decay is not None else (0.0, 0.0, 0.0) for c in self.components]
        if self.isotropic_decay:
            return DavenportCoherence([r[0] for r in rows])
        return ExponentialCoherence(rows)

    def describe(self) -> str:
        parts = []
        for n, c in zip(COMPONENTS, self.components):
            if c.intensity == 0:
                parts.append(f"I_{n} = 0")
                continue
            s = f"{n}: {c.kind} I = {c.intensity:g}"
            if c.length_scale is not None and c.kind != "kaimal":
                s += f" L = {c.length_scale:g} m"
            if c.kind == "kaimal":
                s += f" z = {c.height:g} m"
            if c.decay is not None:
                s += f" decay {c.decay[0]:g}" if self.isotropic_decay else f" decay {list(c.decay)}"
            parts.append(s)
        return "; ".join(parts)


@dataclasses.dataclass(frozen=True)
class AdmittanceSpec:
    """A case's ``[aero.admittance]``: ``kind`` (:data:`ADMITTANCE_KINDS`), ``admittance`` (the
    :class:`jaxaero.buffeting.AbstractAdmittance`), ``pairs`` (tabulated force/component pairs, e.g.
    ``("Lw", "Mw")``; empty unless ``kind = "table"``), ``label`` (what the output prints)."""

    kind: str
    admittance: object
    pairs: tuple = ()
    label: str = ""


def load_turbulence(file, table) -> TurbulenceSpec:
    """Read ``[turbulence]`` (module docstring)."""
    sec = Section(file, "turbulence", table)
    has_u, has_s = sec.has("U"), sec.has("speeds")
    if has_u and has_s:
        raise ValueError(f"{file}: [turbulence] U / speeds: give one of them, not both")
    if has_u:
        speeds = (sec.number("U", positive=True),)
    elif has_s:
        speeds = tuple(float(x) for x in sec.numbers("speeds", positive=True))
    else:
        speeds = None
    default_kind = sec.string("spectrum", choices=SPECTRUM_KINDS)
    comps, iso = [], True
    for n in COMPONENTS:
        if not sec.has(n):
            other = [k for k in table if k not in COMPONENTS and isinstance(table[k], dict)]
            if other:  # a misspelt component table, e.g. [turbulence.uu]
                hint = did_you_mean(other[0], COMPONENTS)
                raise ValueError(f"{file}: [turbulence.{other[0]}]: unknown section{hint}; valid: "
                                 + ", ".join(f"[turbulence.{c}]" for c in COMPONENTS))
            raise ValueError(f"{file}: [turbulence.{n}]: required section is missing (give intensity = 0 for an "
                             "unused component)")
        c = Section(file, f"turbulence.{n}", table[n])
        intensity = c.number("intensity", nonneg=True)
        kind = c.string("spectrum", default=default_kind, choices=SPECTRUM_KINDS)
        L = A = z = decay = None
        if kind in ("von-karman", "n400"):
            L = c.number("length_scale", default=None, positive=True)
        if kind == "n400":
            A = c.number("A", default=None, positive=True)
        if kind == "kaimal":
            z = c.number("height", default=None, positive=True)
        if c.has("decay"):
            v = c.raw("decay")
            if isinstance(v, list):
                decay = tuple(float(x) for x in c.numbers("decay", length=3, nonneg=True))
                iso = False
            else:
                decay = (c.number("decay", nonneg=True),) * 3
        if intensity > 0:
            if kind in ("von-karman", "n400") and L is None:
                c.fail("length_scale", None, f"required for a {kind} component with intensity > 0")
            if kind == "kaimal" and z is None:
                c.fail("height", None, "required for a kaimal component with intensity > 0")
        c.finish(f" for spectrum = {kind!r}")
        comps.append(ComponentSpec(kind, intensity, L, A, z, decay))
    sec.finish()
    spec = TurbulenceSpec(speeds, tuple(comps), iso)
    wrap(file, "turbulence", spec.spectrum)  # the library's own checks, with the file named
    wrap(file, "turbulence", spec.coherence)
    return spec


def load_admittance(file, base, table) -> AdmittanceSpec:
    """Read ``[aero.admittance]`` (module docstring)."""
    sec = Section(file, "aero.admittance", table)
    kind = sec.string("kind", choices=ADMITTANCE_KINDS)
    ctx = f" for kind = {kind!r}"
    if kind != "table":
        forces = None
        if kind != "unit":
            forces = sec.string("forces", default=None)
            if forces is not None and (not forces or any(ch not in "DLM" for ch in forces)
                                       or len(set(forces)) != len(forces)):
                sec.fail("forces", forces, "must be distinct letters of 'DLM', e.g. 'LM'")
        sec.finish(ctx)
        adm = admittance_from_name(kind, forces)
        rows = getattr(adm, "forces", "")
        label = kind if kind == "unit" else f"{kind} on {rows}"
        return AdmittanceSpec(kind, adm, (), label)
    fname = sec.string("file")
    fname = resolve_data_file(base, fname, f"{file} [aero.admittance] file")
    x = sec.string("x", choices=("K", "fhat", "k"))
    convention = sec.string("convention", choices=("amplitude", "squared"))
    td = sec.string("time_dependence", choices=("exp(+iwt)", "exp(-iwt)")) if convention == "amplitude" else None
    extrap = sec.string("extrapolation", default="error", choices=EXTRAPOLATION_POLICIES)
    sec.finish(ctx + f" with convention = {convention!r}")
    pairs_all = [f"{F}{c}" for F in "DLM" for c in COMPONENTS]
    cols = [f"{p}_{s}" for p in pairs_all for s in ("re", "im")] if convention == "amplitude" else pairs_all
    origin = f"from {file} [aero.admittance] file"
    data = read_csv_columns(base / fname, [x], cols, origin=origin)
    where = f"{fname} ({origin})"
    xv = data[x]
    scale = {"K": 1.0, "fhat": 2 * math.pi, "k": 2.0}[x]  # to K = Bω/U
    K = xv * scale
    vals = np.ones((K.size, 3, 3), complex)
    pairs = []
    for i, F in enumerate("DLM"):
        for j, c in enumerate(COMPONENTS):
            p = f"{F}{c}"
            if convention == "amplitude":
                has = [f"{p}_re" in data, f"{p}_im" in data]
                if any(has) and not all(has):
                    raise ValueError(f"{where}: give both columns {p}_re and {p}_im (one is missing)")
                if not all(has):
                    continue
                v = data[f"{p}_re"] + 1j * data[f"{p}_im"]
                _check_admittance_size(where, f"{p}_re/{p}_im", np.abs(v), x, xv, MAX_ADMITTANCE, "|chi|")
                vals[:, i, j] = np.conj(v) if td == "exp(-iwt)" else v
            else:
                if p not in data:
                    continue
                if (data[p] < 0).any():
                    k = int(np.argmax(data[p] < 0))
                    raise ValueError(f"{where}: column {p!r}: |chi|^2 must be >= 0, got {float(data[p][k])!r} "
                                     f"at {x} = {float(xv[k])!r}")
                _check_admittance_size(where, p, data[p], x, xv, MAX_ADMITTANCE**2, "|chi|^2")
                vals[:, i, j] = np.sqrt(data[p])
            pairs.append(p)
    if not pairs:
        raise ValueError(f"{where}: no admittance columns; expected some of {', '.join(cols)}")
    tab = wrap(file, "aero.admittance", TabulatedAdmittance, K, vals, extrapolation=extrap)
    adm = TabulatedAdmittanceModel(tab)
    label = f"table {fname} ({convention}; {', '.join(pairs)}; other pairs chi = 1)"
    return AdmittanceSpec("table", adm, tuple(pairs), label)


#: Largest |χ| accepted from an admittance table: measured admittances are of order 1 (|χ| ≤ 1 for the
#: Sears and Davenport functions, peaks up to about 2 for bluff sections); a larger value is a unit or
#: column mistake that would scale the buffeting forces silently (issue #30 item 6).
MAX_ADMITTANCE = 10.0


def _check_admittance_size(where, column, mag, x, xv, bound, what):
    big = ~(np.abs(mag) <= bound)
    if big.any():
        k = int(np.argmax(big))
        raise ValueError(f"{where}: column {column}: {what} = {float(mag[k]):.6g} at {x} = {float(xv[k])!r} is above "
                         f"{bound:g}: not a plausible aerodynamic admittance (|chi| <= {MAX_ADMITTANCE:g}); check the "
                         "units and the columns")


def load_self_excited(file, table) -> str:
    """Read ``[aero.self_excited]``: its ``kind`` (:data:`SELF_EXCITED_KINDS`)."""
    sec = Section(file, "aero.self_excited", table)
    kind = sec.string("kind", choices=SELF_EXCITED_KINDS)
    sec.finish()
    return kind


def node_coordinates(base, table) -> np.ndarray | None:
    """The span coordinates x (m) of a ``kind = "modal"`` structure with ``mode_shapes_file`` (the CSV's
    ``x`` column, already validated by the structure loader), else None."""
    if not isinstance(table, dict) or table.get("kind") != "modal" or "mode_shapes_file" not in table:
        return None
    path = resolve_data_file(base, table["mode_shapes_file"], "[structure] mode_shapes_file")
    with open(path, newline="", encoding="utf-8") as fh:
        header = next(r for r in csv.reader(fh) if r and r[0].strip() and not r[0].strip().startswith("#"))
    cols = [h.strip() for h in header]
    return read_csv_columns(path, ["x"], [h for h in cols if h != "x"])["x"]
