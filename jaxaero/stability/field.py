"""The autonomous vector field ẋ = f(x; U) of a structure under a force model in steady wind U.

The state is the flat vector x = (η, η̇, s) of :func:`jaxaero.simulate.simulate`: generalised
coordinates η (n_modes,), their velocities η̇ and every internal aerodynamic state s of the model (lag
states of LU/RFA models, filters, the memory of the D10 hysteresis element), flattened in the pytree
order of ``model.init`` (:func:`jax.flatten_util.ravel_pytree`).  ``f`` is the very right-hand side the
coupled simulator integrates (:class:`jaxaero.simulate.CoupledStep`), evaluated in the steady wind
``SteadyWind(U)``: M η̈ + C η̇ + K η = Σ_n w_n Φ_nᵀ F_n(s, q_n, q̇_n), ṡ = g(s, q, q̇).

Section accelerations.  A model that reads q̈ (``uses_acceleration``: ψ̇ of D10, added-mass terms)
gets the acceleration that solves η̈ = a(x, η̈) by fixed-point iteration (:data:`ACCELERATION_ITERATIONS`
sweeps from η̈ = 0; it contracts by the ratio aerodynamic/structural inertia, ~10⁻³ for decks), i.e.
the exact continuous field.  (``simulate`` hands the previous RK4 stage's acceleration instead, an
explicit lag of the same order as its truncation error.)  For q̈-free models f is exactly the
simulator's.

Units: η as the structure's modes (m or rad per unit η), η̇ per second; U in m/s; t in s.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from ..integrate import rk4_step
from ..simulate import CoupledStep
from ..wind.deterministic import SteadyWind

__all__ = ["ACCELERATION_ITERATIONS", "VectorField", "state_size"]

#: Fixed-point sweeps for the section accelerations of q̈-reading models (module docstring).
ACCELERATION_ITERATIONS = 10


class VectorField(eqx.Module):
    """ẋ = f(x) of ``structure`` + ``model`` in steady wind ``U`` (m/s) on the flat state x = (η, η̇, s).

    Built inside traced code as well (``U`` may be a tracer): :meth:`__call__` is the field,
    :meth:`update` the model's once-per-step discrete update (latches; identity for most models),
    :meth:`rest_state` the still deck at η, :meth:`step` one RK4 step of size ``dt`` (s) followed by
    the update, as in :func:`jaxaero.simulate.simulate`.
    """

    structure: eqx.Module
    model: eqx.Module
    U: jax.Array

    def __init__(self, structure, model, U):
        self.structure = structure
        self.model = model
        self.U = jnp.asarray(U, dtype=structure.mode_shapes.dtype)

    # -- pieces of the simulator's step -------------------------------------------------------------

    def _stepper(self):
        return CoupledStep(self.structure, self.model, SteadyWind(self.U), 1.0, (math.inf, math.inf))

    def _tree(self):
        """(template state pytree at rest, unravel) for the flat layout."""
        st = self._stepper()
        n = self.structure.n_modes
        z = jnp.zeros(n, self.U.dtype)
        x0, *_ = st.init(z, z)
        flat, unravel = ravel_pytree(x0)
        return st, x0, flat.shape[0], unravel

    @property
    def n_modes(self) -> int:
        return self.structure.n_modes

    @property
    def size(self) -> int:
        """Length of the flat state (2 n_modes + internal states)."""
        return self._tree()[2]

    def rest_state(self, eta):
        """Flat state of the still deck at η (η̇ = 0; internal states as the model's ``init`` gives them
        for that still deck in the mean wind)."""
        st = self._stepper()
        x0, *_ = st.init(jnp.asarray(eta, self.U.dtype), jnp.zeros_like(jnp.asarray(eta, self.U.dtype)))
        return ravel_pytree(x0)[0]

    def _eval(self, st, unravel, t, x):
        rhs = st._parts()[4]
        tree = unravel(x)
        acc = jnp.zeros(self.n_modes, x.dtype)
        if self.model.uses_acceleration:
            for _ in range(ACCELERATION_ITERATIONS):
                acc = rhs(t, tree, acc)[2]
        xdot, F, acc = rhs(t, tree, acc)
        return ravel_pytree(xdot)[0], F, acc

    def __call__(self, x, t=0.0):
        """ẋ (flat) at state ``x`` and time ``t`` (s; the steady wind makes f autonomous)."""
        st, _, _, unravel = self._tree()
        return self._eval(st, unravel, jnp.asarray(t, x.dtype), x)[0]

    def section_forces(self, x, t=0.0):
        """Section forces (n_nodes, 3) = (D, L, M) per unit length at state ``x``."""
        st, _, _, unravel = self._tree()
        return self._eval(st, unravel, jnp.asarray(t, x.dtype), x)[1]

    def update(self, x, t=0.0):
        """The model's discrete once-per-step update at the end of a step (identity for most models)."""
        st, _, _, unravel = self._tree()
        eta, eta_dot, s = unravel(x)
        kin_fn = st._parts()[2]
        acc = self._eval(st, unravel, jnp.asarray(t, x.dtype), x)[2]
        wind = SteadyWind(self.U).evaluate(jnp.asarray(t, x.dtype)).broadcast((self.structure.n_nodes,))
        s = st.model.update(s, t, kin_fn(eta, eta_dot, acc), wind)
        return ravel_pytree((eta, eta_dot, s))[0]

    def stepper(self):
        """``step(t, x, dt) -> x_next``: one classical RK4 step (:func:`jaxaero.integrate.rk4_step`) of the
        field, then the model's update; the pieces are built once (call this outside a loop)."""
        st, _, _, unravel = self._tree()
        has_update = type(st.model).update is not _identity_update(st.model)

        def f(t, x, c):
            return self._eval(st, unravel, t, x)[0], None, c

        def step(t, x, dt):
            x_new = rk4_step(f, t, x, dt)[0]
            if has_update:
                x_new = self.update(x_new, t + dt)
            return x_new

        return step


def _identity_update(model):
    """The protocol's default (identity) ``update``, to skip it in the loop when a model keeps it."""
    from ..forces.base import AbstractForceModel

    return AbstractForceModel.update


def state_size(structure, model) -> int:
    """Length of the flat state x = (η, η̇, s) (static)."""
    return VectorField(structure, model, 1.0).size
