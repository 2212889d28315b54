"""The README tells the truth: its Python example runs, and .ci/run runs its two set-up commands."""

import pathlib
import re

import jax
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def test_ci_runs_the_readme_commands():
    # the set-up section's blocks: install + main command, the two test commands, the documentation build
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    commands = [line.split("#")[0].strip() for block in _blocks("bash")[:3] for line in block.splitlines()]
    assert len([c for c in commands if c]) == 4
    for cmd in filter(None, commands):
        assert cmd in ci, f"README command {cmd!r} is not run by .ci/run"


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_python_example_runs_and_agrees_with_finite_differences():
    scope = {}
    exec(compile(_blocks("python")[0], "README.md", "exec"), scope)  # noqa: S102
    res = scope["res"]
    # IABSE 1.1a published value 77.45 m/s (docs/reference-values.md#iabse-1-1a-flutter): within 1 %
    assert abs(float(res.U_cr) - 77.45) < 0.01 * 77.45
    assert jax.config.jax_enable_x64
    # the sensitivity w.r.t. the torsional frequency by central finite differences
    import equinox as eqx

    from jaxaero.flutter import flutter_speed

    system, dU = scope["system"], scope["dU"]
    h = 1e-6
    f = system.structure.frequency_hz
    up = eqx.tree_at(lambda s: s.structure.frequency_hz, system, f.at[1].add(h))
    dn = eqx.tree_at(lambda s: s.structure.frequency_hz, system, f.at[1].add(-h))
    fd = (flutter_speed(up, 150.0).U_cr - flutter_speed(dn, 150.0).U_cr) / (2 * h)
    np.testing.assert_allclose(dU.structure.frequency_hz[1], fd, rtol=1e-5)


def test_fit_through_the_simulator_example_recovers_the_truth():
    """The README's second Python example: noise-free synthetic data from c_M = 1.5, so the fit through
    the simulator must return 1.5 (round-off) with a full-rank, successful fit."""
    scope = {}
    exec(compile(_blocks("python")[0], "README.md", "exec"), scope)  # noqa: S102 (defines load_case)
    exec(compile(_blocks("python")[1], "README.md", "exec"), scope)  # noqa: S102
    fit = scope["fit"]
    assert fit.ok and fit.rank == 1
    np.testing.assert_allclose(fit.values["element_damping"], [0.0, 0.0, 1.5], rtol=1e-8, atol=1e-12)
