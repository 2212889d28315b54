"""The force-model protocol v2 shared by every aerodynamic model (docs/concepts/design.md#force-model-protocol).

A force model is a final ``eqx.Module`` whose fields are its parameters (a differentiable pytree).  It
maps the time, the section kinematics and the local wind to section forces per unit length, possibly
through internal aerodynamic states (lag states, filters, latches).  The spine of every run mode:

* ``init(kin0, wind0) -> state``                    internal states at the start of a run (``None`` if none)
* ``forces(state, t, kin, wind) -> F``               instantaneous forces (..., 3) = (D, L, M), pure
* ``state_derivative(state, t, kin, wind)``          d(state)/dt of the continuous internal states
* ``update(state, t, kin, wind) -> state``           discrete update once per time step (latches);
                                                     identity by default
* ``valid(state, t, kin, wind) -> bool``             inputs inside the model's domain (default True)

``t`` is the time in s, passed in by the simulator (models carry no clock of their own: a model that
reads a record, e.g. precomputed FFT buffeting forces or a band-split wind, reads it at ``t``).  ``kin``
is a :class:`Kinematics` (q, q̇, q̈), ``wind`` a :class:`WindSample` that always carries the components
*and their rates* (computed once by the wind, exactly, see :mod:`jaxaero.wind.deterministic`).

The integrator (:mod:`jaxaero.integrate`, one classical RK4 step) calls ``forces`` and
``state_derivative`` at every stage; the simulators (:mod:`jaxaero.simulate`: forced motion and coupled
runs; :mod:`jaxaero.ensemble`) call ``update`` once after each step and turn ``valid() == False`` into the
status ``RESULTS.out_of_range``.  Shapes: every array carries arbitrary leading (node) dimensions;
kinematics and forces have a trailing dimension 3.

Capabilities are typed interfaces, not probes: a model that is linear in its inputs derives from
:class:`AbstractLinearForceModel` and returns its realisation :class:`SectionStateSpace` from
``state_space(U)``, which flutter analysis and frequency-domain buffeting consume.  The class attribute
(or static field) ``uses_acceleration`` says whether ``forces``/``state_derivative`` read ``kin.qddot``;
the coupled simulator branches on it statically.

Units and signs (:mod:`jaxaero.conventions`): q = (y [m] along wind, z [m] up, θ [rad] nose-up);
F = (D [N/m] along wind, L [N/m] up, M [N·m/m] nose-up); wind (U, u along wind, v along span, w up) in m/s,
rates in m/s².
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._validate import check_finite, check_shape
from ..aero.static import AbstractStaticCoefficients
from ..kinematics import Kinematics, WindSample

__all__ = [
    "AbstractForceModel",
    "AbstractLinearForceModel",
    "Kinematics",
    "Linearisation",
    "LinearSumOfForces",
    "NoAerodynamicForces",
    "SectionStateSpace",
    "State",
    "SumOfForces",
    "WindSample",
    "linearise",
    "prepare",
    "sum_of_forces",
]

State = Any


class AbstractForceModel(eqx.Module):
    """Base of all aerodynamic force models (protocol v2, module docstring).  Concrete models are final.

    ``uses_acceleration`` (class attribute or static field, default True): whether
    ``forces``/``state_derivative`` read ``kin.qddot``.  Models that never do set it to False, and the
    coupled simulator then skips handing them stage accelerations (a measurable saving in the hot loop).
    """

    uses_acceleration: ClassVar[bool] = True

    def init(self, kin0: Kinematics, wind0: WindSample) -> State:
        """Internal aerodynamic states at the start of a run (kinematics ``kin0`` and wind ``wind0`` at
        t = 0); memoryless models have none."""
        return None

    @abc.abstractmethod
    def forces(self, state: State, t, kin: Kinematics, wind: WindSample) -> Float[Array, "... 3"]:
        """Section forces (D, L, M) per unit length at time ``t`` (s) for the given state, kinematics
        and wind."""

    def state_derivative(self, state: State, t, kin: Kinematics, wind: WindSample) -> State:
        """Time derivative of the continuous internal states (same pytree structure as ``state``)."""
        return jax.tree_util.tree_map(jnp.zeros_like, state)

    def update(self, state: State, t, kin: Kinematics, wind: WindSample) -> State:
        """Discrete once-per-step update at the end of a step (time ``t``; e.g. switching latches).
        Identity by default."""
        return state

    def valid(self, state: State, t, kin: Kinematics, wind: WindSample) -> Bool[Array, ""]:
        """Whether the inputs lie inside the model's domain (e.g. angles of attack within a coefficient
        table).  The simulators turn ``False`` into the per-sample status ``RESULTS.out_of_range``."""
        return jnp.asarray(True)


class SectionStateSpace(eqx.Module):
    """Linear realisation of a section force model at one mean speed U (rows (D, L, M), columns (y, z, θ)):

        F = F0 + K q + C q̇ + M q̈ + Σ_l E_l ξ_l + B_w (u, v, w) + B_ẇ (u̇, v̇, ẇ),
        ξ̇_l = q̇ − λ_l ξ_l                                            (one lag state (3,) per pole l).

    Fields and units (q = (y [m], z [m], θ [rad]); F = (D [N/m], L [N/m], M [N·m/m])):
        static: (3,) F0, the forces on the still deck in the mean wind [N/m, N/m, N·m/m].
        stiffness: (3, 3) K_a [N/m per m; N/m per rad in the θ column; moment row N·m/m per …].
        damping: (3, 3) C_a [N·s/m per m …] (per unit of q̇).
        mass: (3, 3) M_a aerodynamic added mass [N·s²/m per m …] (zero for quasi-steady-type models).
        lag_rates: (N,) λ_l > 0 in 1/s (N may be 0); for a Roger RFA λ_l = (U/B) d_l.
        lag_outputs: (N, 3, 3) E_l, same units as K_a (ξ_l has the units of q).
        buffeting: (3, 3) B_w, columns (u, v, w) [N/m per m/s …]: the quasi-steady buffeting gain (an
            admittance, where a model has one, is a separate frequency-domain factor).
        buffeting_rate: (3, 3) B_ẇ, columns (u̇, v̇, ẇ) [N/m per m/s² …] (e.g. the CQS phase-lag term
            n_j ẇ; zero for most models).

    Signs: those of :mod:`jaxaero.conventions` (z and L up, θ and M nose-up, y and D along the wind), so
    the aerodynamic stiffness K_a enters the structure as K − K_a.  For harmonic motion q = q̂ e^{iωt} the
    self-excited section transfer is Q(iω) = K + iω C − ω² M + Σ_l E_l iω/(iω + λ_l).
    """

    static: Float[Array, " 3"]
    stiffness: Float[Array, "3 3"]
    damping: Float[Array, "3 3"]
    mass: Float[Array, "3 3"]
    lag_rates: Float[Array, " N"]
    lag_outputs: Float[Array, "N 3 3"]
    buffeting: Float[Array, "3 3"]
    buffeting_rate: Float[Array, "3 3"]

    def __init__(self, static, stiffness, damping, mass=None, lag_rates=None, lag_outputs=None, buffeting=None,
                 buffeting_rate=None):
        self.static = jnp.asarray(static, dtype=jnp.result_type(static, float))
        dtype = self.static.dtype
        z = jnp.zeros((3, 3), dtype)
        self.stiffness = jnp.asarray(stiffness, dtype)
        self.damping = jnp.asarray(damping, dtype)
        self.mass = z if mass is None else jnp.asarray(mass, dtype)
        self.lag_rates = jnp.zeros((0,), dtype) if lag_rates is None else jnp.asarray(lag_rates, dtype)
        self.lag_outputs = (jnp.zeros((0, 3, 3), dtype) if lag_outputs is None else jnp.asarray(lag_outputs, dtype))
        self.buffeting = z if buffeting is None else jnp.asarray(buffeting, dtype)
        self.buffeting_rate = z if buffeting_rate is None else jnp.asarray(buffeting_rate, dtype)

    def __check_init__(self):
        where = "SectionStateSpace."
        check_shape("static", self.static, (3,), where)
        for name in ("stiffness", "damping", "mass", "buffeting", "buffeting_rate"):
            check_shape(name, getattr(self, name), (3, 3), where)
        n = self.lag_rates.shape[0] if self.lag_rates.ndim == 1 else -1
        if self.lag_rates.ndim != 1 or self.lag_outputs.shape != (n, 3, 3):
            raise ValueError(f"{where}lag_rates (N,) and lag_outputs (N, 3, 3) expected, got "
                             f"{tuple(self.lag_rates.shape)} and {tuple(self.lag_outputs.shape)}")
        names = ("static", "stiffness", "damping", "mass", "lag_rates", "lag_outputs", "buffeting", "buffeting_rate")
        for name in names:
            check_finite(name, getattr(self, name), where)

    @property
    def n_lags(self) -> int:
        return self.lag_rates.shape[0]

    def output(self, q, qdot, qddot, xi, uvw, uvw_dot):
        """F (..., 3) for q, q̇, q̈ (..., 3), lag states ξ (..., N, 3), wind (u, v, w) and rates (..., 3)."""
        mv = lambda A, x: jnp.einsum("ij,...j->...i", A, x)  # noqa: E731
        return (self.static + mv(self.stiffness, q) + mv(self.damping, qdot) + mv(self.mass, qddot)
                + jnp.einsum("lij,...lj->...i", self.lag_outputs, xi) + mv(self.buffeting, uvw)
                + mv(self.buffeting_rate, uvw_dot))

    def lag_derivative(self, xi, qdot):
        """ξ̇ (..., N, 3) = q̇ − λ_l ξ_l."""
        return qdot[..., None, :] - jnp.broadcast_to(self.lag_rates[:, None], xi.shape) * xi

    def transfer(self, omega):
        """Self-excited section transfer Q(iω) (ω.shape + (3, 3), complex), ω in rad/s."""
        iw = 1j * jnp.asarray(omega)[..., None, None]
        batch = iw.shape[:-2]  # explicit broadcasting of the (3, 3) / (N, ...) matrices to ω.shape + (...)
        K, C, M = (jnp.broadcast_to(a, batch + (3, 3)) for a in (self.stiffness, self.damping, self.mass))
        Q = K + iw * C + iw**2 * M
        n_lags = self.lag_rates.shape[0]
        lam = jnp.broadcast_to(self.lag_rates[:, None, None], batch + (n_lags, 1, 1))
        lag = iw[..., None, :, :] / (iw[..., None, :, :] + lam)
        return Q + jnp.sum(lag * jnp.broadcast_to(self.lag_outputs, batch + (n_lags, 3, 3)), axis=-3)

    def __add__(self, other: "SectionStateSpace") -> "SectionStateSpace":
        return SectionStateSpace(
            self.static + other.static, self.stiffness + other.stiffness, self.damping + other.damping,
            self.mass + other.mass, jnp.concatenate([self.lag_rates, other.lag_rates]),
            jnp.concatenate([self.lag_outputs, other.lag_outputs]), self.buffeting + other.buffeting,
            self.buffeting_rate + other.buffeting_rate,
        )


class AbstractLinearForceModel(AbstractForceModel):
    """A force model linear in (q, q̇, q̈, wind): ``forces`` is exactly the output of its
    :class:`SectionStateSpace` realisation (about the still deck in the mean wind ``U``), whose lag
    states ξ_l correspond one to one to the model's internal lag states.  Flutter analysis and
    frequency-domain buffeting use ``state_space``; time-domain runs use ``forces``."""

    @abc.abstractmethod
    def state_space(self, U) -> SectionStateSpace:
        """The realisation at mean speed ``U`` (m/s)."""


def prepare(model):
    """``model`` with every static-coefficient curve in it replaced by its
    :meth:`~jaxaero.aero.static.AbstractStaticCoefficients.prepared` form (e.g. spline slopes solved
    once).  The simulators call this outside their time loop; the result is the same function of the
    same parameters (gradients flow through the set-up)."""
    is_curve = lambda x: isinstance(x, AbstractStaticCoefficients)  # noqa: E731
    return jax.tree_util.tree_map(lambda x: x.prepared() if is_curve(x) else x, model, is_leaf=is_curve)


class Linearisation(eqx.Module):
    """Linear force model about a mean state:  F ≈ F0 + K_a q + C_a q̇ + B_w (u, v, w).

    All matrices are (3, 3) per section: rows (D, L, M), columns (y, z, θ) for ``stiffness``/``damping``
    and (u, v, w) for ``buffeting``.  Units: N/m per m (N/rad for the θ column), N·s/m per m, N·s/m²…
    """

    static: Float[Array, " 3"]
    stiffness: Float[Array, "3 3"]
    damping: Float[Array, "3 3"]
    buffeting: Float[Array, "3 3"]


def linearise(model: AbstractForceModel, U, alpha_offset=0.0) -> Linearisation:
    """Tangent linear model of a memoryless force model about a still deck (q = q̇ = 0, plus an optional
    rotation ``alpha_offset``) in mean wind ``U`` (frozen wind, t = 0), by forward-mode autodiff of
    ``model.forces``.  For LQS this reproduces K17 eq. 6 exactly; for QS it is its tangent at the mean
    state."""
    U = jnp.asarray(U, dtype=float)
    q0 = jnp.zeros(3).at[2].set(alpha_offset)
    z3 = jnp.zeros(3)
    t0 = jnp.zeros((), U.dtype)

    def f(q, qdot, uvw):
        kin = Kinematics(q, qdot, z3)
        wind = WindSample.frozen(U, uvw[0], uvw[1], uvw[2])
        return model.forces(model.init(kin, wind), t0, kin, wind)

    F0 = f(q0, z3, z3)
    Ka, Ca, Bw = jax.jacfwd(f, argnums=(0, 1, 2))(q0, z3, z3)
    return Linearisation(F0, Ka, Ca, Bw)


class _AbstractSumOfForces(AbstractForceModel):
    """Shared implementation of :class:`SumOfForces` and :class:`LinearSumOfForces`."""

    models: tuple
    uses_acceleration: bool = eqx.field(static=True)  # any member reads q̈ (set in __init__)

    def __init__(self, *models):
        self.models = tuple(models)
        self.uses_acceleration = any(bool(m.uses_acceleration) for m in self.models)

    def __check_init__(self):
        if not self.models or not all(isinstance(m, AbstractForceModel) for m in self.models):
            raise ValueError(f"{type(self).__name__}: needs one or more force models, got "
                             f"{[type(m).__name__ for m in self.models]}")

    def init(self, kin0, wind0):
        return tuple(m.init(kin0, wind0) for m in self.models)

    def forces(self, state, t, kin, wind):
        out = self.models[0].forces(state[0], t, kin, wind)
        for m, s in zip(self.models[1:], state[1:]):
            out = out + m.forces(s, t, kin, wind)
        return out

    def state_derivative(self, state, t, kin, wind):
        return tuple(m.state_derivative(s, t, kin, wind) for m, s in zip(self.models, state))

    def update(self, state, t, kin, wind):
        return tuple(m.update(s, t, kin, wind) for m, s in zip(self.models, state))

    def valid(self, state, t, kin, wind):
        ok = jnp.asarray(True)
        for m, s in zip(self.models, state):
            ok = ok & m.valid(s, t, kin, wind)
        return ok


class SumOfForces(_AbstractSumOfForces):
    """The sum of several force models acting on the same section, e.g. nonlinear self-excited forces
    plus buffeting forces.  ``models``: the members; the state is the tuple of their states, ``forces``
    the sum, ``valid`` the conjunction; accelerations are handed over if any member reads them
    (``uses_acceleration``, a static field fixed at construction).  A sum of linear models is a
    :class:`LinearSumOfForces` (build either with :func:`sum_of_forces`)."""


class LinearSumOfForces(_AbstractSumOfForces, AbstractLinearForceModel):
    """The sum of linear force models (e.g. MQS/MBM/CMBM self-excited forces plus the LST static and
    buffeting forces, K17 §2.3–2.4): itself linear, its realisation the sum of the members' (lag states
    concatenated in member order)."""

    def __check_init__(self):
        if not all(isinstance(m, AbstractLinearForceModel) for m in self.models):
            raise ValueError(f"LinearSumOfForces: every member must be an AbstractLinearForceModel, got "
                             f"{[type(m).__name__ for m in self.models]}")

    def state_space(self, U) -> SectionStateSpace:
        out = self.models[0].state_space(U)
        for m in self.models[1:]:
            out = out + m.state_space(U)
        return out


def sum_of_forces(*models) -> SumOfForces | LinearSumOfForces:
    """The sum of ``models``: a :class:`LinearSumOfForces` when every member is linear, else a
    :class:`SumOfForces`."""
    if models and all(isinstance(m, AbstractLinearForceModel) for m in models):
        return LinearSumOfForces(*models)
    return SumOfForces(*models)


class NoAerodynamicForces(AbstractLinearForceModel):
    """Zero aerodynamic forces: the structure in vacuo (or in still air with aerodynamics neglected),
    e.g. for free-decay checks of the structural model."""

    uses_acceleration: ClassVar[bool] = False

    def forces(self, state, t, kin, wind):
        return jnp.zeros_like(kin.q)

    def state_space(self, U) -> SectionStateSpace:
        z = jnp.zeros((3, 3), jnp.result_type(U, float))
        return SectionStateSpace(jnp.zeros(3, z.dtype), z, z)
