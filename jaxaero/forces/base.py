"""The force-model protocol shared by every aerodynamic model (DESIGN.md, "The force-model protocol").

A force model is an ``eqx.Module`` whose fields are its parameters (a differentiable pytree).  It maps
section kinematics and the local wind to section forces per unit length, possibly through internal
aerodynamic states (lag states, filters, latches):

* ``init(kin, wind) -> state``                 internal states at the start of a run (``None`` if none)
* ``forces(state, kin, wind) -> F``            instantaneous forces (..., 3) = (D, L, M), pure
* ``state_derivative(state, kin, wind)``       d(state)/dt of the continuous internal states
* ``update(state, kin, wind, dt) -> state``    discrete update once per time step (latches); identity
                                               by default
* ``valid(state, kin, wind) -> bool``          inputs inside the model's domain (default True)
* ``step(state, kin, wind, dt) -> (state, F)``  one forced-motion step with frozen inputs (convenience)

``forces`` and ``state_derivative`` are what the simulator's integrator calls at every Runge–Kutta stage;
``update`` runs once after the step.  Shapes: every array carries arbitrary leading (node) dimensions;
kinematics and forces have a trailing dimension 3.

Units and signs (``jaxaero.conventions``): q = (y [m] along wind, z [m] up, θ [rad] nose-up);
F = (D [N/m] along wind, L [N/m] up, M [N·m/m] nose-up); wind (U, u along wind, v along span, w up) in m/s.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


class Kinematics(eqx.Module):
    """Section kinematics at one instant: displacement, velocity and acceleration, each (..., 3)."""

    q: Float[Array, "... 3"]
    qdot: Float[Array, "... 3"]
    qddot: Float[Array, "... 3"]

    @classmethod
    def still(cls, shape=(), dtype=float) -> "Kinematics":
        z = jnp.zeros((*shape, 3), dtype=dtype)
        return cls(z, z, z)


class WindSample(eqx.Module):
    """Local wind at one instant: mean speed ``U`` and fluctuations ``u`` (along wind), ``v`` (along
    span), ``w`` (vertical, up), all m/s, each of shape (...) (one value per node)."""

    U: Float[Array, "..."]
    u: Float[Array, "..."]
    v: Float[Array, "..."]
    w: Float[Array, "..."]

    def broadcast(self, shape) -> "WindSample":
        return jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, shape), self)


State = Any


class AbstractForceModel(eqx.Module):
    """Base of all aerodynamic force models.  Concrete models are final classes.

    ``uses_acceleration`` (class attribute, default True): whether ``forces``/``state_derivative`` read
    ``kin.qddot``.  Models that never do set it to False, and the coupled simulator then skips handing
    them stage accelerations (a measurable saving in the hot loop).
    """

    uses_acceleration: ClassVar[bool] = True

    def init(self, kin: Kinematics, wind: WindSample) -> State:
        """Internal aerodynamic states at the start of a run; memoryless models have none."""
        return None

    @abc.abstractmethod
    def forces(self, state: State, kin: Kinematics, wind: WindSample) -> Float[Array, "... 3"]:
        """Section forces (D, L, M) per unit length for the given state, kinematics and wind."""

    def state_derivative(self, state: State, kin: Kinematics, wind: WindSample) -> State:
        """Time derivative of the continuous internal states (same pytree structure as ``state``)."""
        return jax.tree_util.tree_map(jnp.zeros_like, state)

    def update(self, state: State, kin: Kinematics, wind: WindSample, dt) -> State:
        """Discrete once-per-step update (e.g. switching latches).  Identity by default."""
        return state

    def valid(self, state: State, kin: Kinematics, wind: WindSample) -> Array:
        """Whether the inputs lie inside the model's domain (e.g. angles of attack within a coefficient
        table).  The simulators turn ``False`` into the per-sample status ``OUT_OF_RANGE``."""
        return jnp.asarray(True)

    def step(self, state: State, kin: Kinematics, wind: WindSample, dt) -> tuple[State, Array]:
        """Advance internal states by ``dt`` with kinematics and wind frozen over the step (RK4 on the
        state equation), apply the discrete update, and return the new state and the forces."""
        f = lambda s: self.state_derivative(s, kin, wind)  # noqa: E731
        k1 = f(state)
        k2 = f(_axpy(state, k1, dt / 2))
        k3 = f(_axpy(state, k2, dt / 2))
        k4 = f(_axpy(state, k3, dt))
        new = jax.tree_util.tree_map(
            lambda s, a, b, c, d: s + dt / 6 * (a + 2 * b + 2 * c + d), state, k1, k2, k3, k4
        )
        new = self.update(new, kin, wind, dt)
        return new, self.forces(new, kin, wind)


def prepare(model):
    """``model`` with every static-coefficient curve in it replaced by its
    :meth:`~jaxaero.aero.static.AbstractStaticCoefficients.prepared` form (e.g. spline slopes solved
    once).  The simulators call this outside their time loop; the result is the same function of the
    same parameters (gradients flow through the set-up)."""
    from ..aero.static import AbstractStaticCoefficients

    is_curve = lambda x: isinstance(x, AbstractStaticCoefficients)  # noqa: E731
    return jax.tree_util.tree_map(lambda x: x.prepared() if is_curve(x) else x, model, is_leaf=is_curve)


def _axpy(x, y, a):
    return jax.tree_util.tree_map(lambda xi, yi: xi + a * yi, x, y)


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
    rotation ``alpha_offset``) in mean wind ``U``, by forward-mode autodiff of ``model.forces``.

    For LQS this reproduces K17 eq. 6 exactly; for QS it is its tangent at the mean state.
    """
    U = jnp.asarray(U, dtype=float)
    q0 = jnp.zeros(3).at[2].set(alpha_offset)
    z3 = jnp.zeros(3)

    def f(q, qdot, uvw):
        kin = Kinematics(q, qdot, z3)
        wind = WindSample(U, uvw[0], uvw[1], uvw[2])
        return model.forces(model.init(kin, wind), kin, wind)

    F0 = f(q0, z3, z3)
    Ka, Ca, Bw = jax.jacfwd(f, argnums=(0, 1, 2))(q0, z3, z3)
    return Linearisation(F0, Ka, Ca, Bw)


class SumOfForces(AbstractForceModel):
    """The sum of several force models acting on the same section, e.g. frequency-independent
    self-excited forces (MQS, MBM, CMBM) plus the static and buffeting forces of LST (K17 §2.3–2.4).

    ``models``: a tuple of force models; the state is the tuple of their states, ``forces`` the sum,
    ``valid`` the conjunction, and accelerations are handed over if any member reads them.
    """

    models: tuple

    def __init__(self, *models):
        self.models = tuple(models)

    def __check_init__(self):
        if not self.models or not all(isinstance(m, AbstractForceModel) for m in self.models):
            raise ValueError(f"SumOfForces: needs one or more force models, got {[type(m).__name__ for m in self.models]}")

    @property
    def uses_acceleration(self) -> bool:  # type: ignore[override]
        return any(m.uses_acceleration for m in self.models)

    def init(self, kin, wind):
        return tuple(m.init(kin, wind) for m in self.models)

    def forces(self, state, kin, wind):
        out = self.models[0].forces(state[0], kin, wind)
        for m, s in zip(self.models[1:], state[1:]):
            out = out + m.forces(s, kin, wind)
        return out

    def state_derivative(self, state, kin, wind):
        return tuple(m.state_derivative(s, kin, wind) for m, s in zip(self.models, state))

    def update(self, state, kin, wind, dt):
        return tuple(m.update(s, kin, wind, dt) for m, s in zip(self.models, state))

    def valid(self, state, kin, wind):
        ok = jnp.asarray(True)
        for m, s in zip(self.models, state):
            ok = ok & m.valid(s, kin, wind)
        return ok


class NoAerodynamicForces(AbstractForceModel):
    """Zero aerodynamic forces: the structure in vacuo (or in still air with aerodynamics neglected),
    e.g. for free-decay checks of the structural model."""

    uses_acceleration: ClassVar[bool] = False

    def forces(self, state, kin, wind):
        return jnp.zeros_like(kin.q)
