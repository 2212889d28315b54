"""jaxaero's XLA:CPU settings (jaxaero.xla_config): how they are merged into ``XLA_FLAGS``, that this jaxlib
accepts them in a fresh process, that a late call says so, and that they change results only by rounding.

Reference values: the flag strings are the documented XLA option names; "accepted" is XLA's own check (it
stops a process whose ``XLA_FLAGS`` names an unknown flag); "only rounding" compares this process with a
subprocess that runs with XLA_FLAGS cleared (XLA's defaults), to 1e-12 relative.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxaero import xla_config
from jaxaero.xla_config import configure_cpu, xla_flags_with

EMIT = "--xla_cpu_use_fusion_emitters=false"


def test_flags_are_added_where_the_user_set_nothing_and_kept_where_they_did():
    assert xla_flags_with("") == EMIT
    assert xla_flags_with("--xla_dump_to=/tmp/d").split() == ["--xla_dump_to=/tmp/d", EMIT]
    # the user's own emitter choice is kept, whatever its value
    assert xla_flags_with("--xla_cpu_use_fusion_emitters=true") == "--xla_cpu_use_fusion_emitters=true"
    assert xla_flags_with(xla_flags_with("")) == xla_flags_with("")  # idempotent
    with pytest.raises(ValueError, match="XLA_FLAGS"):
        xla_flags_with("--xla_dump_to='unbalanced")


def _python(code, timeout=300):
    """stdout of ``python -c code`` in a subprocess with XLA_FLAGS cleared (XLA's defaults)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_configure_cpu_in_a_fresh_process_sets_flags_this_jaxlib_accepts():
    # XLA aborts a process whose XLA_FLAGS names a flag it does not know (a renamed or removed option)
    code = ("import os; from jaxaero.xla_config import configure_cpu; configure_cpu(); import jax.numpy as jnp; "
            "print(os.environ['XLA_FLAGS'], float(jnp.sum(jnp.arange(4.0))))")
    assert _python(code).split() == [EMIT, "6.0"]


def test_a_late_call_raises_unless_the_settings_are_in_effect(monkeypatch):
    import jax.numpy as jnp

    jnp.zeros(1).block_until_ready()  # JAX has started in this process
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/nonexistent")
    with pytest.raises(RuntimeError, match="before the first JAX computation"):
        configure_cpu()
    assert configure_cpu(strict=False) == "--xla_dump_to=/nonexistent"
    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/nonexistent"  # unchanged
    monkeypatch.setenv("XLA_FLAGS", xla_flags_with(""))
    assert configure_cpu() == xla_flags_with("")  # already in effect: nothing to do, no error
    assert xla_config.backend_started()


def _results() -> dict:
    """A QS section simulation (the benchmarks/simulate.py case, 30 s) and the IABSE 1.1a flutter solve."""
    import jax.numpy as jnp

    from jaxaero import flutter as fl
    from jaxaero.aero.static import PolynomialStaticCoefficients
    from jaxaero.forces.quasi_steady import QuasiSteady
    from jaxaero.io import load_case
    from jaxaero.simulate import simulate
    from jaxaero.structure import section_model
    from jaxaero.wind import HarmonicWind

    coef = jnp.asarray([[0.7, 0.2, 3.0, 0.0], [-0.2, 4.5, -5.0, -60.0], [0.05, 1.1, -2.0, -20.0]])
    structure = section_model([28710.0, 28710.0], 2.992e6, [0.401, 0.444, 0.913], 0.01, dofs="yzt")
    model = QuasiSteady(PolynomialStaticCoefficients(coef), 33.15, 1.25, 0.0, (0.0, 0.25, 0.25))
    res = simulate(structure, model, HarmonicWind.vertical_gust(40.0, 2.0, 0.3), dt=0.01, n_steps=3000)
    case = load_case("iabse-1.1a")
    r = fl.flutter_speed(fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho), 100.0)
    return dict(q=np.asarray(res.q).tolist(), F=np.asarray(res.forces).tolist(), ok=bool(res.ok),
                U_cr=float(r.U_cr), f_cr=float(r.f_cr), flutter_ok=bool(r.ok))


def test_results_equal_those_under_xla_defaults_to_rounding():
    # this process runs with the test session's settings (jaxaero's, unless JAXAERO_TEST_XLA=default); the
    # subprocess with XLA_FLAGS cleared: XLA's defaults, what a library user gets without configure_cpu
    here = _results()
    code = ("import json, sys, jax; jax.config.update('jax_enable_x64', True); "
            f"sys.path.insert(0, {os.path.dirname(os.path.abspath(__file__))!r}); "
            "from test_xla_config import _results; print(json.dumps(_results()))")
    there = json.loads(_python(code).splitlines()[-1])
    assert here["ok"] and there["ok"] and here["flutter_ok"] and there["flutter_ok"]
    for key in ("q", "F"):
        a, b = np.asarray(here[key]), np.asarray(there[key])
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), key
    for key in ("U_cr", "f_cr"):
        assert abs(here[key] - there[key]) <= 1e-12 * abs(there[key]), key


def test_enable_cache_keeps_the_programs_a_script_compiles(tmp_path):
    # a fresh process opts in, compiles one program: its entry lands in the directory (JAX's own cache files)
    code = ("import jax, jaxaero, pathlib, sys\n"
            "d = jaxaero.enable_cache(sys.argv[1])\n"
            "jax.jit(lambda x: x * 2.0 + 1.0)(3.0).block_until_ready()\n"
            "print(str(d), len([p for p in pathlib.Path(d).rglob('*') if p.is_file()]))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR",)}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "cache")], capture_output=True, text=True,
                         env=env, timeout=120, check=True).stdout.split()
    assert out[0] == str(tmp_path / "cache") and int(out[1]) >= 1
    from jaxaero.xla_config import enable_cache

    with pytest.raises(ValueError, match="min_compile_time_s = -1.0"):
        enable_cache(tmp_path / "other", min_compile_time_s=-1.0)
