"""The top-level API of ``jaxaero``: lazy entry points (PEP 562) that keep ``import jaxaero`` light."""

from __future__ import annotations

import importlib
import pathlib
import subprocess
import sys

import pytest

import jaxaero

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", sorted(jaxaero._LAZY))
def test_each_lazy_name_resolves_to_its_module_object(name):
    value = getattr(jaxaero, name)
    assert value is getattr(importlib.import_module(jaxaero._LAZY[name]), name)
    assert name in dir(jaxaero) and name in jaxaero.__all__


def test_unknown_names_raise_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_entry_point'"):
        jaxaero.no_such_entry_point  # noqa: B018
    assert not hasattr(jaxaero, "simulate_") and "__getattr__" in vars(jaxaero)


def test_the_simulate_submodule_is_not_shadowed():
    # `simulate` is the submodule (its function is jaxaero.simulate.simulate), never a lazy name
    import jaxaero.simulate as sim

    assert "simulate" not in jaxaero._LAZY and sim.__name__ == "jaxaero.simulate"
    assert jaxaero.simulate_forced is sim.simulate_forced


def test_import_jaxaero_imports_neither_jax_nor_a_submodule():
    code = ("import sys, jaxaero; "
            "print(sorted(m for m in sys.modules if m == 'jax' or m.startswith(('jax.', 'jaxaero.', 'numpy'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    assert out.strip() == "[]"
    code = "import sys, jaxaero; dir(jaxaero); print('jax' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT).stdout.strip() == "False"
