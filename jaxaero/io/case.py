"""The :class:`Case`: a loaded case file (deck, structure, aerodynamic data, model, wind, simulation).

A case is pure data plus the few operations that turn it into library objects: its force models
(through the registry, :mod:`jaxaero.forces.registry`, via :mod:`jaxaero.io.models`), its wind
(:mod:`jaxaero.wind`), its rational fit (:mod:`identification.rational`) and a coupled run
(:func:`jaxaero.simulate.simulate`).  Loading is in :mod:`jaxaero.io.load`.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import warnings
from typing import Any

import numpy as np

from ..forces.registry import ModelContext, get
from ..simulate import simulate
from ..wind.deterministic import HarmonicWind, SteadyWind, TimeSeriesWind
from .models import force_model, modewise

__all__ = ["Case", "WindSpec", "SimulationSpec", "LU_DEFAULT_LAGS"]

LU_DEFAULT_LAGS = 3


@dataclasses.dataclass(frozen=True)
class WindSpec:
    """Wind of a case.  ``kind`` ∈ {"steady", "harmonic", "timeseries", "turbulent"}; ``U`` mean speed (m/s).

    Harmonic: ``frequency_hz``, ``u_amplitude`` (m/s), ``w_amplitude`` (m/s) or ``w_angle_deg``
    (w = U tan(angle), scales with U), ``u_phase_deg``, ``w_phase_deg`` (tuples, one per frequency).
    Time series: ``dt`` (s) and ``u``, ``v``, ``w`` sample arrays (m/s) at t = k·dt.
    Turbulent: one point-wise record of (u, v, w) drawn at each mean speed from a von Kármán spectrum
    (``intensity`` (I_u, I_v, I_w), ``length_scale`` (L_u, L_v, L_w) m) by the spectral representation
    (:class:`jaxaero.wind.SpectralRepresentation`, frequencies up to ``f_max`` Hz), ``duration`` s at
    ``dt`` s, random key ``seed`` — the same record for the same seed, a reproducible run.
    """

    kind: str
    U: float
    frequency_hz: tuple = ()
    u_amplitude: tuple = ()
    w_amplitude: tuple | None = None
    w_angle_deg: tuple | None = None
    u_phase_deg: tuple = ()
    w_phase_deg: tuple = ()
    dt: float | None = None
    u: Any = None
    v: Any = None
    w: Any = None
    intensity: tuple | None = None
    length_scale: tuple | None = None
    duration: float | None = None
    f_max: float | None = None
    seed: int = 0

    def build(self, U=None):
        """The :mod:`jaxaero.wind` object at mean speed ``U`` (default: the case's)."""
        U = self.U if U is None else float(U)
        if self.kind == "steady":
            return SteadyWind(U)
        if self.kind == "harmonic":
            f = np.asarray(self.frequency_hz)
            if self.w_angle_deg is not None:
                w_amp = U * np.tan(np.deg2rad(np.asarray(self.w_angle_deg)))
            else:
                w_amp = np.asarray(self.w_amplitude)
            return HarmonicWind(U, f, u_amplitude=np.asarray(self.u_amplitude), w_amplitude=w_amp,
                                u_phase=np.deg2rad(np.asarray(self.u_phase_deg)),
                                w_phase=np.deg2rad(np.asarray(self.w_phase_deg)))
        if self.kind == "turbulent":
            return self._turbulent(U)
        return TimeSeriesWind(U, self.dt, u=self.u, v=self.v, w=self.w)

    def _turbulent(self, U):
        import jax

        from ..wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

        n = int(round(self.duration / self.dt)) + 1
        gen = SpectralRepresentation(VonKarmanSpectrum(self.intensity, self.length_scale), DavenportCoherence(8.0),
                                     [0.0], dt=self.dt, n_samples=n, f_max=self.f_max, components=("u", "v", "w"))
        w = gen.sample(jax.random.key(int(self.seed)), U)
        return TimeSeriesWind(U, self.dt, u=np.asarray(w.u)[:, 0], v=np.asarray(w.v)[:, 0], w=np.asarray(w.w)[:, 0])


@dataclasses.dataclass(frozen=True)
class SimulationSpec:
    """Default time-integration settings: ``dt`` (s), ``duration`` (s), ``initial_eta`` (tuple or
    None), ``save_every`` (int)."""

    dt: float
    duration: float
    initial_eta: tuple | None = None
    save_every: int = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Case:
    """A loaded case: deck data, structure, aerodynamic data, default model, wind and simulation.

    Fields: ``name``, ``description``, ``source`` (citation); ``B`` (m), ``rho`` (kg/m³), ``alpha0``
    (mean incidence, rad); ``structure`` (a :class:`jaxaero.structure.AbstractStructure`);
    ``static_coefficients`` (:class:`jaxaero.aero.static.AbstractStaticCoefficients`);
    ``flutter_derivatives`` (:class:`jaxaero.aero.derivatives.AbstractFlutterDerivatives` or None);
    ``model_name`` (a registered force-model name, :func:`jaxaero.forces.registry.names`: "ST" | "LST" |
    "QS" | "LQS" | "LU" | …); ``aero_centre`` (m_D, m_L, m_M) in chords;
    ``wind_spec`` (:class:`WindSpec` or None); ``simulation`` (:class:`SimulationSpec` or None);
    ``path`` (the TOML file); ``n_lags`` (lag poles of the LU model's RFA, default 3); ``mode_names``
    (the structure's modes in case order, :attr:`modes`).  ``static_coefficients`` may be None for a case
    with flutter derivatives only (p-k flutter); its force models then raise a ``ValueError``.
    """

    name: str
    description: str
    source: str
    B: float
    rho: float
    alpha0: float
    structure: Any
    static_coefficients: Any
    flutter_derivatives: Any
    model_name: str
    aero_centre: tuple
    wind_spec: WindSpec | None
    simulation: SimulationSpec | None
    path: pathlib.Path | None
    n_lags: int = LU_DEFAULT_LAGS
    # the modes' names in case order ([structure] mode_names; default y/z/theta, mode1, mode2, …)
    mode_names: tuple = ()
    # buffeting sections (jaxaero.io.turbulence): [turbulence], [aero.admittance], [aero.self_excited],
    # and the span coordinates (m) of a modal structure read from mode_shapes_file (None otherwise)
    turbulence: Any = None
    admittance: Any = None
    self_excited: str | None = None
    node_coordinates: Any = None
    # the [model] options given in the file (validated by the catalogue, jaxaero.forces.registry), the
    # skew-wind coefficient surfaces of [aero.skew], and the file's TOML data as read (for save_case)
    model_options: dict = dataclasses.field(default_factory=dict)
    other_model_options: dict = dataclasses.field(default_factory=dict)  # [models.NAME] tables
    skew_coefficients: Any = None
    data: dict | None = dataclasses.field(default=None, repr=False)
    _cache: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @property
    def modes(self) -> tuple[str, ...]:
        """Names of the structure's modes in case order ([structure] mode_names, else ``mode1``, …)."""
        n = self.structure.n_modes
        if len(self.mode_names) == n:
            return tuple(self.mode_names)
        return tuple(f"mode{i + 1}" for i in range(n))

    @property
    def alpha0_deg(self) -> float:
        return math.degrees(self.alpha0)

    @property
    def U(self) -> float | None:
        """The case's mean wind speed (m/s), or None when the file has no [wind]."""
        return None if self.wind_spec is None else self.wind_spec.U

    @property
    def where(self) -> str:
        """Prefix of this case's error messages: the file name, or ``case 'name'``."""
        return self.path.name if self.path is not None else f"case {self.name!r}"

    def check_fd_range(self, f_hz, U) -> None:
        """Raise the flutter-derivative table's out-of-range ``ValueError`` — naming the file, the K reached
        and the policies available — when the reduced frequencies K = 2πfB/U of the frequencies ``f_hz``
        (Hz) at the mean speeds ``U`` (m/s) leave the range the table's ``extrapolation`` allows.  For
        the commands to call before a traced run (inside ``jit`` the table can only stop the run with a
        message that cannot name the K).  No-op for analytic FDs or a case without FDs."""
        fd = self.flutter_derivatives
        fd = getattr(fd, "base", fd)  # a table moved to another axis (ShiftedFlutterDerivatives)
        if fd is None or not hasattr(fd, "check_K"):
            return
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        u = np.atleast_1d(np.asarray(U, dtype=float))
        fd.check_K(2 * math.pi * f[None, :] * self.B / u[:, None], what="K = 2πfB/U")

    def model_context(self, U: float | None = None, name: str | None = None, options=None) -> ModelContext:
        """The :class:`jaxaero.forces.registry.ModelContext` of this case at mean speed ``U`` (default:
        the case's): static coefficients, FDs, B, ρ, α0, aerodynamic centre, structure, skew coefficients,
        the wind, the lazily fitted RFA (:meth:`rational_fit`), the flutter layer's mode-wise builders and the
        ``options`` of the model (default: the case's ``[model]`` options when ``name`` is the case's model
        or None, else its ``[models.NAME]`` options, else none — the model's defaults)."""
        if options is None:
            if name is None or name.upper() == self.model_name:
                options = self.model_options
            else:
                options = self.other_model_options.get(name.upper(), {})
        U = self.U if U is None else U
        n_lags = options.get("n_lags", self.n_lags) if isinstance(options, dict) else self.n_lags
        return ModelContext(
            static_coefficients=self.static_coefficients, B=self.B, rho=self.rho, alpha0=self.alpha0,
            aero_centre=self.aero_centre, flutter_derivatives=self.flutter_derivatives,
            structure=self.structure, U=U,
            rational=None if self.flutter_derivatives is None else (
                lambda: self.rational_fit(int(n_lags)).to_rfa()),
            modewise=modewise, skew_coefficients=self.skew_coefficients,
            wind=None if self.wind_spec is None or self.wind_spec.kind not in ("timeseries", "turbulent") else (
                lambda: self.wind(U)),
            options=dict(options), where=self.where,
        )

    def with_model(self, name: str | None = None, *, model=None, **options) -> "Case":
        """A copy of this case with another force model: ``name`` a catalogue name (default: the case's),
        ``options`` its options (validated like a case file; given ones replace the case's when ``name`` is
        the case's model), and ``model`` a built or fitted model whose option fields (its field names,
        e.g. ``beta``, ``psi_threshold``) are taken over.  Save it with :func:`jaxaero.io.save_case`."""
        from ..forces.registry import model_options, validate_options

        name = (name or self.model_name).upper()
        base = dict(self.model_options) if name == self.model_name else dict(self.other_model_options.get(name, {}))
        if model is not None:
            base.update(model_options(name, model))
        base.update(options)
        opts = validate_options(name, base, self.where, complete=False)
        other = dict(self.other_model_options)
        if name != self.model_name:
            other.setdefault(self.model_name, dict(self.model_options))
        new = dataclasses.replace(self, model_name=name, model_options=opts, other_model_options=other,
                                  n_lags=int(opts.get("n_lags", self.n_lags)), _cache={})
        new.force_model()  # validate the combination now (errors name the case file)
        return new

    def force_model(self, name: str | None = None, U: float | None = None, options=None):
        """The force model ``name`` (default: the case's), built by the registry
        (:func:`jaxaero.io.models.force_model`; names: :func:`jaxaero.forces.registry.names`).

        * ST/LST/QS/LQS: from the case's static coefficients, B, ρ, α0 and aerodynamic centre.
        * LU: :class:`jaxaero.forces.unsteady.LinearUnsteady` with the RFA of :meth:`rational_fit`
          (self-excited forces) and the static coefficients at α0 (static + LQS buffeting forces).
        * The frequency-independent K17 models, which need the flutter derivatives and the mean speed
          ``U`` (default: the case's): CQS — the nonlinear corrected QS model (K*, m_j from the FDs at
          the reduced frequency of the mean of the structure's natural frequencies, K17's (f_h + f_α)/2);
          MQS — least-squares MQS over the FDs' K range; MBM / CMBM — mode-by-mode FDs frozen at the
          still-air / complex in-wind modes (section cases).  MQS, MBM and CMBM carry self-excited forces
          only, so they are returned as :class:`jaxaero.forces.base.SumOfForces` with the LST static and
          buffeting forces (as in K17).
        """
        needs = get(name or self.model_name).needs
        if self.static_coefficients is None and "skew_coefficients" not in needs:
            raise ValueError(f"{self.where}: the {(name or self.model_name).upper()} force model needs static "
                             "coefficients: add an [aero.static] section (this case has flutter derivatives only: "
                             "p-k flutter runs on them)")
        return force_model(self, name, U, options)

    def rfa_K(self) -> np.ndarray:
        """Reduced frequencies K = Bω/U at which the LU model's RFA is fitted: the knots of a tabulated
        FD set (its K range), else 60 log-spaced points in ``FLAT_PLATE_K`` (0.05 … 5)."""
        return self.model_context().fd_K()

    def rational_fit(self, n_lags: int | None = None, **kwargs):
        """Roger RFA (``n_lags`` shared lag poles, default the case's ``n_lags``) fitted to the case's
        flutter derivatives at :meth:`rfa_K` by variable projection
        (:func:`identification.rational.fit_flutter_derivatives`; ``kwargs`` passed on).  Returns the
        :class:`identification.rational.RationalFit` (``.to_rfa()`` gives the RFA); cached per
        (n_lags, kwargs)."""
        n_lags = self.n_lags if n_lags is None else n_lags
        if isinstance(n_lags, bool) or not isinstance(n_lags, (int, np.integer)) or n_lags < 1:
            raise ValueError(f"case {self.name!r}: n_lags = {n_lags!r}: must be an integer >= 1")
        if self.flutter_derivatives is None:
            raise ValueError(f"{self.where}: [model] name = 'LU': the LU model needs flutter derivatives; add an "
                             "[aero.flutter_derivatives] section (its Roger RFA is fitted to them)")
        key = (int(n_lags), tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key not in self._cache:
            K = self.rfa_K()
            fd = np.asarray(self.flutter_derivatives(K), dtype=float)
            # imported here: the identification package (SciPy statistics, the fits) is needed only by
            # the cases that fit an RFA, and importing it costs every other command ~1 s of start-up
            from identification.rational import fit_flutter_derivatives

            self._cache[key] = fit_flutter_derivatives(K, fd, int(n_lags), **kwargs)
        return self._cache[key]

    def wind(self, U=None):
        """The case's wind at mean speed ``U`` (default: the case's).  A case without [wind] gives a
        steady wind and needs ``U``."""
        if self.wind_spec is None:
            if U is None:
                raise ValueError(f"case {self.name!r} has no [wind] section: give U")
            return SteadyWind(float(U))
        key = ("wind", None if U is None else float(U))
        if self.wind_spec.kind == "turbulent":  # one record per mean speed, drawn once
            if key not in self._cache:
                self._cache[key] = self.wind_spec.build(U)
            return self._cache[key]
        return self.wind_spec.build(U)

    def n_steps(self, duration=None, dt=None, save_every=None) -> tuple[int, float, int]:
        """(n_steps, dt, save_every) for a run: round(duration/dt), shortened to a multiple of save_every
        (with a ``UserWarning`` saying so; never lengthened)."""
        sim = self.simulation
        dt = dt if dt is not None else (sim.dt if sim else None)
        duration = duration if duration is not None else (sim.duration if sim else None)
        save_every = save_every if save_every is not None else (sim.save_every if sim else 1)
        if dt is None or duration is None:
            raise ValueError(f"case {self.name!r} has no [simulation] section: give dt and duration")
        if not (float(dt) > 0) or not math.isfinite(float(dt)):
            raise ValueError(f"dt must be > 0 (s), got {dt!r}")
        if not (float(duration) > 0) or not math.isfinite(float(duration)):
            raise ValueError(f"duration must be > 0 (s), got {duration!r}")
        if not isinstance(save_every, int) or save_every < 1:
            raise ValueError(f"save_every must be an int >= 1, got {save_every!r}")
        ratio = float(duration) / float(dt)
        if not ratio <= 2**31 - 1:  # jaxaero.simulate.MAX_STEPS
            raise ValueError(f"duration = {duration!r} s / dt = {dt!r} s = {ratio:.3g} steps: more than the "
                             f"{2**31 - 1} steps of one run; raise dt or shorten the run")
        n = max(1, int(round(ratio)))
        if n % save_every:  # never lengthen the run: shorten it to the last multiple, and say so
            if save_every > n:
                raise ValueError(f"save_every = {save_every} is longer than the whole run ({n} steps of {dt!r} s)")
            m = n - n % save_every
            warnings.warn(f"case {self.name!r}: save_every = {save_every} does not divide the {n} steps of the run: "
                          f"running {m} steps ({m * float(dt):g} s instead of {n * float(dt):g} s)",
                          UserWarning, stacklevel=3)
            n = m
        return n, float(dt), save_every

    def run(self, model=None, U=None, duration=None, dt=None, save_every=None, eta0=None, **kwargs):
        """Coupled run with :func:`jaxaero.simulate.simulate`.

        Args:
            model: a model name ("QS", …), a force-model object, or None for the case's model.
            U: mean wind speed (m/s; default the case's).  duration, dt (s), save_every: override
                [simulation].  eta0: initial generalised displacements (default ``initial_eta``).
            kwargs: passed to ``simulate`` (``eta_dot0``, ``divergence_limit``).
        Returns:
            :class:`jaxaero.simulate.SimulationResult`.
        """
        if model is None or isinstance(model, str):
            model = self.force_model(model, U=U)  # per-speed models: built for this run's U
        n, dt, save_every = self.n_steps(duration, dt, save_every)
        if eta0 is None and self.simulation is not None and self.simulation.initial_eta is not None:
            eta0 = np.asarray(self.simulation.initial_eta)
        return simulate(self.structure, model, self.wind(U), dt=dt, n_steps=n, eta0=eta0,
                        save_every=save_every, **kwargs)
