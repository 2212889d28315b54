"""Tests of jaxaero._validate, the one validator: concrete -> ValueError naming field and value,
traced -> skipped (``traced="skip"``) or a run-time ``eqx.error_if`` (``traced="error"``).

Expected messages and indices follow from the inputs built here (the first offending entry in
row-major order, as ``numpy.argwhere`` finds it).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import _validate as v


def test_is_traced_and_concrete_or_none():
    x = jnp.arange(3.0)
    assert not v.is_traced(x) and v.is_concrete(x)
    np.testing.assert_array_equal(v.concrete_or_none(x), [0.0, 1.0, 2.0])

    def f(y):
        assert v.is_traced(y) and not v.is_concrete(y)
        assert v.concrete_or_none(y) is None
        return y

    jax.jit(f)(x)
    assert v.fmt_value(np.float64(0.2)) == "0.2"
    assert v.as_float_array(np.arange(3)).dtype == jnp.result_type(float)
    assert v.as_float_array(np.ones(2, np.float32)).dtype == jnp.float32


@pytest.mark.parametrize(
    "check, bad, message",
    [
        (v.check_positive, [1.0, 2.0, 0.0], r"^Owner\.B must be > 0; got 0\.0 at B\[2\]\.$"),
        (v.check_positive, -1.5, r"^Owner\.B must be > 0; got -1\.5\.$"),
        (v.check_positive, [1.0, np.nan], r"^Owner\.B: non-finite value nan at B\[1\]\.$"),
        (v.check_nonnegative, [[0.0, -1e-3]], r"^Owner\.B must be >= 0; got -0\.001 at B\[0, 1\]\.$"),
        (v.check_finite, [0.0, np.inf], r"^Owner\.B: non-finite value inf at B\[1\]\.$"),
        (v.check_damping_ratio, [0.01, 1.0], r"^Owner\.B must be in \[0, 1\); got 1\.0 at B\[1\]\.$"),
        (v.check_damping_ratio, [np.nan], r"^Owner\.B must be in \[0, 1\); got nan at B\[0\]\.$"),
    ],
)
def test_elementwise_concrete_errors(check, bad, message):
    with pytest.raises(ValueError, match=message):
        check("B", np.asarray(bad), "Owner.")


@pytest.mark.parametrize(
    "check, good",
    [
        (v.check_positive, [1e-300, 2.0]),
        (v.check_nonnegative, [0.0, 3.0]),
        (v.check_finite, [-1e300, 0.0]),
        (v.check_damping_ratio, [0.0, 0.999]),
    ],
)
def test_elementwise_valid_returns_value(check, good):
    x = jnp.asarray(good)
    assert check("x", x) is x
    # traced, "error": the wrapped value equals the input
    np.testing.assert_array_equal(jax.jit(lambda y: check("x", y, traced="error"))(x), x)


@pytest.mark.parametrize(
    "check, bad",
    [
        (v.check_positive, [1.0, 0.0]),
        (v.check_nonnegative, [-1.0]),
        (v.check_finite, [np.nan]),
        (v.check_damping_ratio, [1.5]),
    ],
)
def test_elementwise_traced_policies(check, bad):
    bad = jnp.asarray(bad)
    # "skip": no error inside jit (validation is the constructor's job on concrete inputs)
    np.testing.assert_array_equal(jax.jit(lambda y: check("B", y, "Owner."))(bad), bad)
    # "error": a run-time error naming the field
    with pytest.raises(Exception, match=r"Owner\.B"):
        jax.block_until_ready(jax.jit(lambda y: check("B", y, "Owner.", traced="error"))(bad))


def test_positive_traced_error_message_and_grad():
    with pytest.raises(Exception, match=r"k must be finite and > 0 \(a traced value was not\)"):
        jax.block_until_ready(jax.jit(lambda y: v.check_positive("k", y, traced="error"))(jnp.array(-1.0)))
    # error_if is transparent to differentiation
    g = jax.grad(lambda y: v.check_positive("k", y, traced="error") ** 2)(3.0)
    assert float(g) == 6.0


def test_bad_traced_policy():
    with pytest.raises(ValueError, match=r"traced='raise' is not a valid policy"):
        v.check_positive("B", 1.0, traced="raise")


def test_check_in_range():
    x = np.array([0.1, 0.5, 3.5])
    with pytest.raises(ValueError, match=r"^T\.K = 3\.5 is outside the table \[0\.1, 3\.0\]; widen it\.$"):
        v.check_in_range("K", x, 0.1, 3.0, "T.", what="the table", hint="; widen it")
    inside = x[:2]
    assert v.check_in_range("K", inside, 0.1, 3.0) is inside
    f = jax.jit(lambda y: v.check_in_range("K", y, 0.1, 3.0, traced="error", what="the table"))
    np.testing.assert_array_equal(f(jnp.asarray(x[:2])), x[:2])
    with pytest.raises(Exception, match="K is outside the table"):
        jax.block_until_ready(f(jnp.asarray(x)))
    # concrete query, traced bounds (a fitted table): still checked at run time
    g = jax.jit(lambda hi: v.check_in_range("K", jnp.asarray(x), 0.1, hi, traced="error"))
    with pytest.raises(Exception, match="K is outside"):
        jax.block_until_ready(g(3.0))
    np.testing.assert_array_equal(g(4.0), x)


def test_check_choice():
    assert v.check_choice("bc_type", "natural", ("not-a-knot", "natural")) == "natural"
    with pytest.raises(
        ValueError, match=r"^S\.bc_type='cubic' is not a valid end condition; valid: 'not-a-knot', 'natural'\.$"
    ):
        v.check_choice("bc_type", "cubic", ("not-a-knot", "natural"), "S.", what="end condition")


def test_check_shape_runs_under_traces():
    with pytest.raises(ValueError, match=r"^M\.q0: expected shape \(3,\), got \(2,\)$"):
        v.check_shape("q0", np.zeros(2), (3,), "M.")

    def f(y):
        return v.check_shape("q0", y, (3,))

    with pytest.raises(ValueError, match="expected shape"):
        jax.jit(f)(jnp.zeros(2))
    np.testing.assert_array_equal(jax.jit(f)(jnp.ones(3)), np.ones(3))


def test_check_increasing_and_grid():
    with pytest.raises(ValueError, match=r"^x must be strictly increasing; x\[2\] = 1\.0 <= x\[1\] = 1\.0\.$"):
        v.check_increasing("x", np.array([0.0, 1.0, 1.0]))
    with pytest.raises(Exception, match="x must be strictly increasing"):
        jax.block_until_ready(jax.jit(lambda y: v.check_increasing("x", y, traced="error"))(jnp.array([1.0, 0.0])))
    with pytest.raises(ValueError, match=r"^G\.K must be 1-D; got shape \(2, 2\)\.$"):
        v.check_grid("K", np.ones((2, 2)), "G.")
    with pytest.raises(ValueError, match=r"K needs at least 2 points; got 1"):
        v.check_grid("K", np.ones(1))
    with pytest.raises(ValueError, match=r"K: non-finite value nan at K\[1\]"):
        v.check_grid("K", np.array([0.0, np.nan, 2.0]))
    with pytest.raises(ValueError, match=r"K must be strictly increasing; K\[1\] = -1\.0 <= K\[0\] = 0\.0"):
        v.check_grid("K", np.array([0.0, -1.0]))
    grid = np.array([0.0, 1.0])
    assert v.check_grid("K", grid) is grid
    with pytest.raises(ValueError, match=r"K needs at least 3 points; got 2"):
        v.check_grid("K", grid, min_points=3)


def test_check_table_and_same_length():
    t = np.zeros((4, 3, 6))
    assert v.check_table("values", t, (3, 6)) is t
    assert v.check_table("values", t, (3, None)) is t
    with pytest.raises(ValueError, match=r"^values must have shape \(n, 3, 6\); got \(4, 3, 5\)\.$"):
        v.check_table("values", t[..., :5], (3, 6))
    bad = t.astype(complex)
    bad[2, 1, 4] = complex(np.nan, 0.0)
    with pytest.raises(ValueError, match=r"^values\[2, 1, 4\] \(row 1 col 4\) is not finite: \(nan\+0j\)\.$"):
        v.check_table("values", bad, (3, 6), describe=lambda i: f"row {i[1]} col {i[2]}")
    msg = r"^values must have one row per K point: expected leading dimension 5, got shape \(4, 3, 6\)\.$"
    with pytest.raises(ValueError, match=msg):
        v.check_same_length("values", t, "K", np.arange(5.0))
    assert v.check_same_length("values", t, "K", np.arange(4.0)) is t


def test_finite_describe():
    with pytest.raises(ValueError, match=r"^slopes: non-finite value nan at slopes\[1\] \(C_L\)\.$"):
        v.check_finite("slopes", np.array([0.0, np.nan, 0.0]), describe=lambda i: ("C_D", "C_L", "C_M")[i[0]])
