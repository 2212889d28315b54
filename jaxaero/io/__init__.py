"""Case files (TOML + CSV), coefficient / flutter-derivative tables and simulation results.

A *case* is one TOML file plus optional CSV tables next to it.  It describes a deck (width, air
density, mean incidence), its structure, its aerodynamic data, the default force model, the wind and
the simulation settings.  Nothing is ever pickled: every number lives in a plain-text file a person can
read, diff and cite.  Embedded reference cases live in ``jaxaero/cases/`` (``list_cases()``); any other
``.toml`` file is loaded by path (``load_case("my_deck.toml")``).

Case file format
================

CSV paths are **relative to the TOML file**.  Units are SI; angles are in degrees in files (the key says
so: ``alpha0_deg``) and in radians inside the library.  Signs follow :mod:`jaxaero.conventions`:
``y`` along the wind, ``z`` up, ``θ`` nose-up; drag along wind, lift up, moment nose-up.  Unknown
sections or keys are errors (typos are caught), and so is every key that the chosen ``kind`` does not
use.

``[case]`` (required)
    ``name`` (string, default: the file stem), ``description`` (string, default ""),
    ``source`` (string, **required**: the citation of the data).

``[deck]`` (required)
    ``B`` deck width/chord in m (> 0, required); ``rho`` air density in kg/m³ (> 0, default 1.225);
    ``alpha0_deg`` mean angle of incidence of the wind on the deck in degrees (default 0).

``[structure]`` (required) — ``kind`` is one of:

    ``"section"``: uncoupled section model, one mode per DOF (:func:`jaxaero.structure.section_model`).
        ``dofs`` (string over ``y``, ``z``, ``t``; default ``"yzt"``); ``mass`` in kg/m (scalar, or one
        value per translational DOF in ``dofs`` order, e.g. ``[m_y, m_z]`` for ``"yzt"``); ``inertia``
        in kg·m²/m (required iff ``t`` in ``dofs``); ``frequency_hz`` (one per DOF, in ``dofs`` order);
        ``damping_ratio`` (scalar or one per DOF, in [0, 1)); ``span`` strip length in m (default 1, so
        masses and forces are per unit length).
    ``"modal"``: uncoupled modes (:class:`jaxaero.structure.ModalStructure`).  ``modal_mass``,
        ``frequency_hz``, ``damping_ratio`` (lists of n_modes; damping may be a scalar) and either
        ``mode_shapes = [[y, z, θ], ...]`` (one triple per mode, a single node of strip length
        ``span``, default 1 m) or ``mode_shapes_file = "modes.csv"`` with columns
        ``x, y1, z1, theta1, y2, z2, theta2, ...`` (x = node span coordinate in m, strictly increasing;
        strip weights by the trapezoid rule, :func:`jaxaero.structure.span_model`).  The CSV may carry
        only the non-zero DOF columns of each mode (absent columns are zero; each mode needs one).
        Instead of ``modal_mass``: ``mass_per_length`` m (kg/m, on y and z) and/or
        ``inertia_per_length`` I (kg·m²/m) — the modal masses are then computed from the shapes,
        M_i = m∫(φ_y² + φ_z²)dx + I∫φ_θ²dx (the structure's strip weights).
    ``"matrix"``: full generalised matrices (:class:`jaxaero.structure.MatrixStructure`).  ``mass``,
        ``damping``, ``stiffness`` (n × n lists of lists), ``mode_shapes = [[y, z, θ], ...]`` (one per
        generalised coordinate, single node), ``span`` (default 1).
    ``"typical-section"``: two-DOF (z, θ) section with the mass centre ``offset`` m downstream of the
        rotation axis (:func:`jaxaero.structure.typical_section`).  ``mass`` (kg/m), ``inertia_cg``
        (kg·m²/m about the mass centre), ``frequency_z_hz``, ``frequency_theta_hz``, ``damping_ratio``
        (scalar or [ζ_z, ζ_θ]), ``offset`` (m, default 0), ``span`` (default 1).

    Every kind also takes ``mode_names`` (one unique string per mode, e.g. ``["VS1", "TS1"]``; default
    ``y``/``z``/``theta`` for sections, ``mode1``, ``mode2``, … otherwise): the names results report
    the modes by, in case order (``jaxaero flutter --json``: ``mode_names``, ``in_wind_modes``), and
    ``elastic_axis`` (m downstream of mid-chord): where the structure's rotation axis is, used to
    place aerodynamic data given about another axis (``reference_axis`` below).

``[aero.static]`` (required, except in a case with ``[aero.flutter_derivatives]`` and no ``[model]``,
which runs p-k flutter only) — static coefficients C_D, C_L, C_M (forces over ½ρU²B, moment over
½ρU²B²); ``reference_axis`` (below); ``kind`` is one of:

    ``"table"``: ``file`` = CSV with columns ``alpha_deg, CD, CL, CM`` (alpha strictly increasing),
        C² cubic spline (:class:`jaxaero.aero.static.TabulatedStaticCoefficients`);
        ``extrapolation`` = ``"error"`` (default) | ``"clamp"`` | ``"linear"``;
        ``bc_type`` = ``"not-a-knot"`` (default) | ``"natural"``.
    ``"polynomial"``: ``CD``, ``CL``, ``CM`` = lists of coefficients of ascending powers of α in rad
        (lengths may differ; missing high powers are zero).
    ``"linear"``: ``values = [CD, CL, CM]`` at ``alpha0_deg`` (default 0; the linearisation angle, not
        the deck incidence), ``slopes = [CD', CL', CM']`` per rad.

``[aero.flutter_derivatives]`` (optional) — ``kind`` is ``"flat-plate"`` (Theodorsen, about mid-chord),
``"quasi-steady"`` (the exact quasi-steady FDs from ``[aero.static]`` at ``alpha0_deg``, their slopes
and ``aero_centre = [m_D, m_L, m_M]`` (default: ``[model] aero_centre``), no tabulation:
:class:`jaxaero.aero.derivatives.QuasiSteadyFlutterDerivatives`; about the static coefficients' axis)
or ``"table"``: ``file`` = CSV with column ``x`` and the 18 names of
:func:`jaxaero.conventions.fd_names` for the ``convention`` (``P1*..P6*, H1*..H6*, A1*..A6*`` for
``"scanlan-up"`` and ``"simiu-scanlan"``; ``p1*.., h1*.., a1*..`` for ``"zasso"``); ``convention``
(required: ``"scanlan-up"``, ``"simiu-scanlan"`` or ``"zasso"``); ``x`` = ``"K"`` (K = Bω/U) or
``"vstar"`` (V* = U/(fB)); default ``"vstar"`` for zasso, ``"K"`` otherwise; the x column may be
increasing or decreasing (rows are sorted; a repeated value is an error naming file and value);
``bc_type`` as above; ``extrapolation`` = ``"error"`` (default) | ``"clamp"`` | ``"linear"`` |
``"quasi-steady"``: below the table's smallest K the exact quasi-steady limits (from ``[aero.static]``
and ``aero_centre``, default ``[model] aero_centre``, else the table's own centres at its first knot,
K17 eq. 11), blended continuously into the first knot, with ``extrapolation_high`` (``"error"`` |
``"clamp"`` | ``"linear"``) above the largest K; the same policy serves flutter, static divergence
(from the exact K → 0 limit, independent of where the table starts) and buffeting.  Values are
converted exactly to the canonical scanlan-up convention on read.

``reference_axis`` (``[aero.static]``, ``[aero.flutter_derivatives]`` flat-plate and table): the axis
the data are given about — ``"elastic-axis"`` (the structure's rotation axis; the default),
``"mid-chord"`` or a number (m downstream of mid-chord); the last two need ``[structure]
elastic_axis``.  The data are moved exactly to the rotation axis (FDs:
:class:`jaxaero.flutter.ShiftedFlutterDerivatives`; static coefficients: C_M + ē C_L, ē = (x_EA −
x_ref)/B).  An eccentric section (a typical section's ``offset`` ≠ 0 or an ``elastic_axis`` off
mid-chord) without a stated ``reference_axis`` loads with a ``UserWarning``.

``[model]`` (optional) — ``name``: a model of the force-model registry
(:mod:`jaxaero.forces.registry`; ``jaxaero.forces.registry.names()``) that is not built per mean speed:
``"ST"`` | ``"LST"`` | ``"QS"`` | ``"LQS"`` (default ``"QS"``, K17 eqs. 2–6) or ``"LU"``, or any model
registered by the user.  Only the keys the chosen model declares are valid: ``aero_centre = [m_D, m_L,
m_M]`` in chords downstream of the rotation axis (default 0; quasi-steady family only, an error for
LU).  ``"LU"`` (linear unsteady, K17 eqs. 7–8, M25 eqs. 5–8) needs ``[aero.flutter_derivatives]``: a
Roger RFA with ``n_lags`` shared lag poles (integer ≥ 1, default 3; key valid only for LU) is fitted by
variable projection (:func:`identification.rational.fit_flutter_derivatives`) to the FDs over the
table's K range (a flat plate: K ∈ [0.05, 5]) when the force model is first built, and the model is
:class:`jaxaero.forces.unsteady.LinearUnsteady` (self-excited forces through lag states, LQS
buffeting and static forces from ``[aero.static]`` at ``alpha0_deg``, unit admittance).  The models
built for one mean speed (CQS, MQS, MBM, CMBM: :meth:`Case.force_model` with ``U``) are chosen at run
time (``jaxaero simulate --model``), not in the file.

``[wind]`` (optional; default steady wind with the speed given at run time) — ``U`` mean speed in m/s
(required), ``kind`` is one of:

    ``"steady"`` (default): no fluctuations.
    ``"harmonic"``: ``frequency_hz`` (scalar or list); vertical amplitude as ``w_angle_deg``
        (w = U tan(angle), scales with U) **or** ``w_amplitude`` (m/s); ``u_amplitude`` (m/s);
        ``u_phase_deg``, ``w_phase_deg`` (degrees); each scalar or one per frequency; components are
        ``a cos(2π f t + φ)``.
    ``"timeseries"``: ``file`` = CSV with columns ``t`` (s, uniform, starting at 0) and any of
        ``u, v, w`` (m/s; missing components are zero), linearly interpolated; runs longer than the
        record are errors.

``[turbulence]``, ``[aero.admittance]``, ``[aero.self_excited]`` (optional; read by ``jaxaero buffet``) —
the turbulent wind (mean speed(s); spectrum kind, intensity, length scale and coherence decay per component
u, v, w; zero intensity for unused components), the aerodynamic admittance (``unit``, ``sears``,
``davenport`` = D as |χ|², ``davenport-amplitude``/``iabse`` = D on the amplitudes, or a ``table`` of
complex χ per force and component with its convention) and the self-excited forces of the frequency-domain
analysis (``model``, ``fd``, ``none``): documented key by key in :mod:`jaxaero.io.turbulence`.  A modal
structure read from ``mode_shapes_file`` keeps the CSV's ``x`` as ``Case.node_coordinates`` (span models).

``[simulation]`` (optional) — ``dt`` time step (s, > 0), ``duration`` (s, > 0), ``initial_eta`` (one
value per generalised coordinate, default 0), ``save_every`` (int ≥ 1, default 1).  The number of steps
is ``round(duration/dt)``, shortened to a multiple of ``save_every`` (with a warning; never lengthened).

CSV files
=========
Comma separated, first non-comment line is the header, lines starting with ``#`` are comments (use them
for provenance), blank lines are ignored, every cell must be a finite number.  Unknown or missing
columns are errors.

Errors
======
Every problem is a ``ValueError`` whose message starts with the file name and names the field and the
offending value, e.g. ``deck.toml: [structure] frequency_hz = [0.1, -0.3]: must be > 0 (entry 1 is
-0.3)`` or ``static.csv (from deck.toml [aero.static] file): column 'CL', line 7: 'nan' is not a finite
number``.

Results
=======
:func:`write_result_csv` writes a coupled run as CSV with columns ``t, eta_1 … eta_n, y, z, theta, D,
L, M`` (section displacements and forces per unit length at node 0); :func:`read_result_csv` reads it
back; :func:`result_summary` gives the status (a :class:`jaxaero._results.RESULTS` name and code), RMS
(root mean square about zero) and maximum absolute values.

Package layout (app layer: may import the whole core and :mod:`identification`)
==============================================================================
:mod:`~jaxaero.io.schema` (sections, keys, validation messages), :mod:`~jaxaero.io.tables`
(coefficient / FD CSV tables), :mod:`~jaxaero.io.case` (:class:`Case`), :mod:`~jaxaero.io.load`
(:func:`load_case`, :func:`list_cases`), :mod:`~jaxaero.io.models` (force models through the registry;
registers MBM and CMBM, which need the flutter analysis), :mod:`~jaxaero.io.results` (result CSV,
summaries, status fields).
"""

from .._tables import read_csv_columns
from ..forces.registry import FLAT_PLATE_K as LU_FLAT_PLATE_K
from .case import LU_DEFAULT_LAGS, Case, SimulationSpec, WindSpec
from .load import case_model_names, embedded_case_path, list_cases, load_case, parse_overrides
from .models import force_model, per_speed
from .results import (
    RESULT_QUANTITIES,
    is_successful,
    read_result_csv,
    result_columns,
    result_summary,
    status_fields,
    structure_dofs,
    write_result_csv,
)
from .save import save_case, write_toml
from .schema import FD_KINDS, STATIC_KINDS, STRUCTURE_KINDS, TOP_LEVEL, WIND_KINDS
from .tables import (
    read_flutter_derivatives_csv,
    read_static_csv,
    write_flutter_derivatives_csv,
    write_static_csv,
)

__all__ = [
    "save_case",
    "write_toml",
    "parse_overrides",
    "Case",
    "WindSpec",
    "SimulationSpec",
    "load_case",
    "list_cases",
    "embedded_case_path",
    "case_model_names",
    "force_model",
    "per_speed",
    "read_csv_columns",
    "read_static_csv",
    "write_static_csv",
    "read_flutter_derivatives_csv",
    "write_flutter_derivatives_csv",
    "write_result_csv",
    "read_result_csv",
    "result_summary",
    "structure_dofs",
    "result_columns",
    "status_fields",
    "is_successful",
    "RESULT_QUANTITIES",
    "LU_DEFAULT_LAGS",
    "LU_FLAT_PLATE_K",
    "STRUCTURE_KINDS",
    "STATIC_KINDS",
    "FD_KINDS",
    "WIND_KINDS",
    "TOP_LEVEL",
]
