"""jaxaero: differentiable bridge-deck aerodynamics.

The package is layered (docs/concepts/design.md#layers; enforced on the source by
tests/test_layering.py, function-local imports included):

* **core** — :mod:`~jaxaero.conventions`, :mod:`~jaxaero._results`, :mod:`~jaxaero._validate`,
  :mod:`~jaxaero._tables`, :mod:`~jaxaero.kinematics`, :mod:`~jaxaero.structure`, :mod:`~jaxaero.aero`,
  :mod:`~jaxaero.wind`, :mod:`~jaxaero.forces` (with the force-model registry,
  :mod:`jaxaero.forces.registry`), :mod:`~jaxaero.integrate`, :mod:`~jaxaero.simulate`,
  :mod:`~jaxaero.ensemble`, :mod:`~jaxaero.buffeting`, :mod:`~jaxaero.flutter`, the forced-motion
  experiments, :mod:`~jaxaero.xla_config` (XLA:CPU settings, applied only on request); it never
  imports the app layer nor :mod:`identification`;
* **identification** (a sibling package) — fits through the simulators; imports only the core;
* **app** — :mod:`jaxaero.io` (case files), :mod:`jaxaero.cases` (embedded cases), :mod:`jaxaero.cli`
  (the ``jaxaero`` command, one module per command), :mod:`jaxaero.plotting`; may import everything.

The main entry points are available from the top level, resolved lazily on first access (PEP 562)::

    import jaxaero
    case = jaxaero.load_case("iabse-1.1a")
    res = jaxaero.flutter_speed(jaxaero.DerivativeSystem(...), ...)

Importing ``jaxaero`` itself imports no submodule (and so neither JAX nor NumPy) and never changes JAX's
global configuration (the CLI, notebooks and tests enable float64 themselves); a name of :data:`_LAZY` is
imported from its module the first time it is read.  ``simulate`` is deliberately *not* a top-level
name: it is the submodule :mod:`jaxaero.simulate` (the function is ``jaxaero.simulate.simulate``), and a
lazy function of the same name would be shadowed as soon as the submodule is imported.
"""

# name -> module that defines it.  A literal table: tests/test_layering.py reads it as the imports of this
# module (every target is a core module, except ``load_case``, the one documented app-layer re-export).
_LAZY = {
    # case files (app layer, resolved only when read; see tests/test_layering.py, FACADE_APP_EXPORTS)
    "load_case": "jaxaero.io",
    # the opt-in persistent compilation cache (the CLI's, for Python scripts)
    "enable_cache": "jaxaero.xla_config",
    # structures
    "ModalStructure": "jaxaero.structure",
    "MatrixStructure": "jaxaero.structure",
    "section_model": "jaxaero.structure",
    "typical_section": "jaxaero.structure",
    "span_model": "jaxaero.structure",
    # time domain
    "simulate_forced": "jaxaero.simulate",
    "run_ensemble": "jaxaero.ensemble",
    # flutter and divergence
    "DerivativeSystem": "jaxaero.flutter",
    "RationalSystem": "jaxaero.flutter",
    "LinearModelSystem": "jaxaero.flutter",
    "QuasiSteadySystem": "jaxaero.flutter",
    "flutter_speed": "jaxaero.flutter",
    "divergence_speed": "jaxaero.flutter",
    "eigen_sweep": "jaxaero.flutter",
    # frequency-domain buffeting
    "buffeting_response": "jaxaero.buffeting",
    # the one status enumeration
    "RESULTS": "jaxaero._results",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'jaxaero' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later reads skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
