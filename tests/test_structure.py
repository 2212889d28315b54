"""Structural model: matrices from modal data, strip integration, validation."""

import numpy as np
import pytest

from jaxaero.structure import (
    MatrixStructure,
    ModalStructure,
    section_model,
    span_model,
    trapezoid_weights,
    typical_section,
)


def test_section_model_matrices():
    # M = diag(m), K = diag(m ω²), C = diag(2ζmω) by definition of modal frequency/damping.
    s = section_model(mass=22740.0, inertia=2.47e6, frequency_hz=[0.1, 0.278], damping_ratio=0.003, dofs="zt")
    w = 2 * np.pi * np.array([0.1, 0.278])
    m = np.array([22740.0, 2.47e6])
    np.testing.assert_allclose(np.diag(s.stiffness_matrix()), m * w**2, rtol=1e-14)
    np.testing.assert_allclose(np.diag(s.damping_matrix()), 2 * 0.003 * m * w, rtol=1e-14)
    np.testing.assert_allclose(s.natural_frequencies_hz(), [0.1, 0.278], rtol=1e-12)
    # unit mode shapes: z of mode 0, θ of mode 1
    q = s.node_displacements(np.array([2.0, 0.1]))
    np.testing.assert_allclose(q, [[0.0, 2.0, 0.1]])


def test_typical_section_offset_couples_and_lowers_frequencies():
    # Zero offset → uncoupled frequencies exactly; an offset couples the modes: the coupled frequencies
    # separate (the lower one drops below min(f_z, f_θ)), a classical invariant of the two-DOF section.
    s0 = typical_section(10.0, 1.0, 1.0, 2.0, 0.01, offset=0.0)
    np.testing.assert_allclose(s0.natural_frequencies_hz(), [1.0, 2.0], rtol=1e-12)
    s1 = typical_section(10.0, 1.0, 1.0, 2.0, 0.01, offset=0.1)
    f = np.asarray(s1.natural_frequencies_hz())
    assert f[0] < 1.0 and f[1] > 2.0
    M = np.asarray(s1.mass_matrix())
    np.testing.assert_allclose(M, [[10.0, -1.0], [-1.0, 1.1]])


def test_strip_integration_of_uniform_load():
    # A uniform lift of 1 N/m on a sine mode over [0, L]: ∫ sin(πx/L) dx = 2L/π (trapezoid → exact as n → ∞).
    L = 100.0
    x = np.linspace(0, L, 401)
    shapes = np.zeros((x.size, 3, 1))
    shapes[:, 1, 0] = np.sin(np.pi * x / L)
    s = span_model([1.0], [0.2], [0.01], shapes, x)
    F = np.zeros((x.size, 3))
    F[:, 1] = 1.0
    f = float(s.generalised_force(F)[0])
    assert abs(f - 2 * L / np.pi) < 1e-4 * 2 * L / np.pi
    np.testing.assert_allclose(trapezoid_weights([0.0, 1.0, 3.0]), [0.5, 1.5, 1.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(modal_mass=[-1.0], frequency_hz=[1.0], damping_ratio=[0.01]), "modal_mass must be > 0"),
        (dict(modal_mass=[1.0], frequency_hz=[0.0], damping_ratio=[0.01]), "frequency_hz must be > 0"),
        (dict(modal_mass=[1.0], frequency_hz=[1.0], damping_ratio=[1.0]), r"damping_ratio must be in \[0, 1\)"),
        (dict(modal_mass=[1.0], frequency_hz=[1.0, 2.0], damping_ratio=[0.01]), "frequency_hz: expected shape"),
        (dict(modal_mass=[1.0], frequency_hz=[np.nan], damping_ratio=[0.01]), "frequency_hz: non-finite"),
    ],
)
def test_modal_structure_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ModalStructure(mode_shapes=np.ones((1, 3, 1)), **kwargs)


def test_mode_shape_shape_mismatch():
    with pytest.raises(ValueError, match="mode_shapes"):
        ModalStructure([1.0, 1.0], [1.0, 2.0], [0.01, 0.01], np.ones((1, 3, 3)))
    with pytest.raises(ValueError, match="weights"):
        ModalStructure([1.0], [1.0], [0.01], np.ones((2, 3, 1)), weights=[1.0])


def test_matrix_structure_validation():
    sh = np.zeros((1, 3, 2))
    with pytest.raises(ValueError, match="mass must be positive definite"):
        MatrixStructure(np.diag([1.0, -1.0]), np.zeros((2, 2)), np.eye(2), sh)
    with pytest.raises(ValueError, match="mass must be symmetric"):
        MatrixStructure([[1.0, 0.5], [0.0, 1.0]], np.zeros((2, 2)), np.eye(2), sh)
    with pytest.raises(ValueError, match="damping: expected shape"):
        MatrixStructure(np.eye(2), np.zeros((3, 3)), np.eye(2), sh)
    with pytest.raises(ValueError, match="dofs"):
        section_model(1.0, 1.0, [1.0], 0.01, dofs="zq")
