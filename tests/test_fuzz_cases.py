"""Fuzz/property tests (issue #15 item 9): random mutations of the embedded cases never give a traceback
or a silent non-finite number.

Every example takes one embedded case (``jaxaero/cases/*.toml``), applies one to three random mutations
— drop a key, replace a value by NaN/±inf/0/negative/huge/tiny numbers or a wrong type, scale a number,
misspell a key, change a list's length or nesting, turn a table into a scalar, add an unknown key — and
writes the result as TOML next to copies of the case CSVs.  The invariant:

* the loader (:func:`jaxaero.io.load_case`) either raises a ``ValueError`` whose message names the file,
  or returns a case whose every number (deck, structure matrices, mode shapes, static coefficients and
  flutter derivatives at the mean incidence, wind, simulation settings) is finite;
* the CLI called in-process (:func:`jaxaero.cli.main`) exits 0, 1 (a run status) or 2 (an input error
  printed without a traceback naming the file or flag); never raises, and its JSON holds no NaN.

Hypothesis runs derandomized (a fixed seed: the same examples every run, no example database), with
``deadline=None`` (the first load of a case builds JAX arrays).  The loader properties run 550 mutated
cases (450 structural mutations, 100 with numbers scaled to extremes), the CLI property 30 (flag and
case mutations: most exit 2 before compiling; those that compute share the compiled programs).

Issue #30 adds the newer surfaces, 1,020 cases in about a minute on 2 cores: data-file names of a case
(500: inside the case's folder or refused naming the name), reliability ``--random`` specs (300: refused
naming the flag, or distinct names and targets), admittance tables (120: refused naming the file, or finite
and |χ| <= 10) and in-wind ``--speeds`` outside the domain (100: exit 2 before any work).
"""

from __future__ import annotations

import copy
import json
import math
import pathlib
import shutil
import string
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxaero.cli import main
from jaxaero.io import load_case

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CASES_DIR = pathlib.Path(__file__).resolve().parents[1] / "jaxaero" / "cases"
CASE_NAMES = sorted(p.stem for p in CASES_DIR.glob("*.toml"))
BASE = {name: tomllib.loads((CASES_DIR / f"{name}.toml").read_text(encoding="utf-8")) for name in CASE_NAMES}

def fuzz_settings(max_examples):
    return settings(max_examples=max_examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.function_scoped_fixture])


# ------------------------------------------------------------------------------------------------
# A small TOML writer (tomllib only reads)
# ------------------------------------------------------------------------------------------------


def _key(k) -> str:
    k = str(k)
    return k if k and all(c in string.ascii_letters + string.digits + "_-" for c in k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else repr(v)  # repr: 'inf', '-inf', '1e+300'
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(data: dict) -> str:
    """TOML text of nested dicts (tables) of scalars, lists and inline tables."""
    lines = []

    def table(d, prefix):
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (scalars or not subs):
            lines.append(f"[{'.'.join(_key(p) for p in prefix)}]")
        for k, v in scalars.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs.items():
            table(v, prefix + [k])

    top = {k: v for k, v in data.items() if not isinstance(v, dict)}
    for k, v in top.items():
        lines.append(f"{_key(k)} = {_value(v)}")
    table({k: v for k, v in data.items() if isinstance(v, dict)}, [])
    return "\n".join(lines) + "\n"


def test_writer_round_trips_every_embedded_case():
    # the writer must reproduce the parsed cases exactly, or the fuzz would test the writer
    for name, data in BASE.items():
        assert tomllib.loads(dumps(data)) == data, name


# ------------------------------------------------------------------------------------------------
# Mutations
# ------------------------------------------------------------------------------------------------

BAD_NUMBERS = [math.nan, math.inf, -math.inf, 0, 0.0, -1.0, -1e300, 1e300, 1e308, 1e-300, 5e-324, 2**62, -7]
BAD_VALUES = BAD_NUMBERS + [True, "x", "", "nan", [], [math.nan], [[1.0]], {}, {"a": 1}, [1, "a"], [1.0] * 7]


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


def _parent(data, path):
    d = data
    for k in path[:-1]:
        d = d[k]
    return d


def _typo(draw, key: str) -> str:
    if not key:
        return "x"
    i = draw(st.integers(0, len(key) - 1))
    how = draw(st.sampled_from(["drop", "swap", "insert", "upper"]))
    if how == "drop" and len(key) > 1:
        return key[:i] + key[i + 1:]
    if how == "swap" and i + 1 < len(key) and key[i] != key[i + 1]:
        return key[:i] + key[i + 1] + key[i] + key[i + 2:]
    if how == "upper" and key[i].isalpha() and key[i].islower():
        return key[:i] + key[i].upper() + key[i + 1:]
    return key[:i] + draw(st.sampled_from("aeiou_xz")) + key[i:]


def _mutate_number(draw, v):
    factor = draw(st.sampled_from([-1.0, 0.0, 1e-300, 1e300, 1e10, 1e-10, math.nan, math.inf]))
    out = v * factor
    return int(out) if isinstance(v, int) and math.isfinite(out) and abs(out) < 2**62 else float(out)


def _mutate(draw, data):
    # a section first (uniformly), then a key or sub-table in it: every section gets its share
    top = draw(st.sampled_from(sorted(data)))
    inner = list(_paths(data[top], (top,))) if isinstance(data[top], dict) else []
    path = draw(st.sampled_from([(top,)] + inner + inner))  # keys twice as likely as the section itself
    parent, key = _parent(data, path), path[-1]
    v = parent[key]
    op = draw(st.sampled_from(["drop", "value", "value", "scale", "typo", "shape", "extra"]))
    if op == "drop":
        del parent[key]
    elif op == "value":
        parent[key] = copy.deepcopy(draw(st.one_of(
            st.sampled_from(BAD_VALUES),
            st.floats(allow_nan=True, allow_infinity=True),
            st.integers(-10**6, 10**6),
            st.text(max_size=4),
        )))
    elif op == "scale":
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            parent[key] = _mutate_number(draw, v)
        elif isinstance(v, list) and v:
            j = draw(st.integers(0, len(v) - 1))
            x = v[j]
            if isinstance(x, (int, float)) and not isinstance(x, bool):
                v[j] = _mutate_number(draw, x)
            elif isinstance(x, list) and x and isinstance(x[0], (int, float)):
                x[0] = _mutate_number(draw, x[0])
    elif op == "typo":
        parent[_typo(draw, str(key))] = parent.pop(key)
    elif op == "shape":
        how = draw(st.sampled_from(["shorten", "extend", "nest", "wrap", "unwrap", "scalar"]))
        if how == "shorten" and isinstance(v, list):
            parent[key] = v[:-1]
        elif how == "extend" and isinstance(v, list) and v:
            parent[key] = v + [copy.deepcopy(v[-1])]
        elif how == "nest" and isinstance(v, list):
            parent[key] = [v]
        elif how == "wrap":
            parent[key] = [v] if not isinstance(v, dict) else [1.0]
        elif how == "unwrap" and isinstance(v, list) and v:
            parent[key] = v[0]
        else:
            parent[key] = 1.0
    else:  # an unknown key or table where one is expected
        target = parent if draw(st.booleans()) else (v if isinstance(v, dict) else parent)
        target[draw(st.sampled_from(["extra", "frequncy_hz", "dampng_ratio", "U", "file", "kind"]))] = \
            copy.deepcopy(draw(st.sampled_from(BAD_VALUES + [1.0, "table"])))


def _numeric_leaves(d, prefix=()):
    """Paths (keys, then list indices) to every number of a parsed case."""
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _numeric_leaves(v, prefix + (k,))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            yield prefix + (k,)
        elif isinstance(v, list):
            for i, x in enumerate(v):
                if isinstance(x, (int, float)) and not isinstance(x, bool):
                    yield prefix + (k, i)
                elif isinstance(x, list):
                    yield from (prefix + (k, i, j) for j, y in enumerate(x) if isinstance(y, (int, float)))


@st.composite
def extreme_cases(draw, names=tuple(CASE_NAMES)):
    """Cases whose numbers keep their sign and type but are scaled to extremes (1e-300 … 1e308): they pass
    the per-field checks, so whatever they break must be caught further on (never a silent inf/NaN)."""
    name = draw(st.sampled_from(names))
    data = copy.deepcopy(BASE[name])
    leaves = list(_numeric_leaves(data))
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(leaves))
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        factor = draw(st.sampled_from([1e-300, 1e-150, 1e-20, 1e20, 1e150, 1e300, 1e308]))
        v = parent[path[-1]]
        parent[path[-1]] = float(v) * factor if isinstance(v, float) or factor < 1 else int(min(v * factor, 2**62))
    return name, data


@st.composite
def mutated_cases(draw, names=tuple(CASE_NAMES)):
    name = draw(st.sampled_from(names))
    data = copy.deepcopy(BASE[name])
    for _ in range(draw(st.integers(1, 3))):
        if not data:
            break
        _mutate(draw, data)
    return name, data


# ------------------------------------------------------------------------------------------------
# Invariants
# ------------------------------------------------------------------------------------------------


def _finite(what, x):
    a = np.asarray(x, dtype=complex if np.iscomplexobj(np.asarray(x)) else float)
    assert np.all(np.isfinite(a)), f"silent non-finite number in {what}: {a}"


def assert_case_is_finite(case):
    """Every number a loaded case hands to the library is finite."""
    for k in ("B", "rho", "alpha0"):
        _finite(k, getattr(case, k))
    s = case.structure
    for k in ("mass_matrix", "damping_matrix", "stiffness_matrix"):
        if hasattr(s, k):
            _finite(f"structure.{k}", getattr(s, k)())
    _finite("structure.mode_shapes", s.mode_shapes)
    _finite("structure.weights", s.weights)
    if case.static_coefficients is not None:
        _finite("static coefficients at alpha0", case.static_coefficients(np.asarray(case.alpha0)))
    if case.flutter_derivatives is not None:
        _finite("flutter derivatives", case.flutter_derivatives(np.array([0.3, 1.0])))
    w = case.wind_spec
    if w is not None:
        for k in ("U", "frequency_hz", "u_amplitude", "w_amplitude", "w_angle_deg", "u_phase_deg", "w_phase_deg",
                  "dt", "u", "v", "w"):
            val = getattr(w, k)
            if val is not None and not (isinstance(val, tuple) and not val):
                _finite(f"wind.{k}", val)
    sim = case.simulation
    if sim is not None:
        _finite("simulation", [sim.dt, sim.duration, *(sim.initial_eta or ())])


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    for csv in CASES_DIR.glob("*.csv"):
        shutil.copy(csv, d / csv.name)
    return d


def _write(workdir, name, data) -> pathlib.Path:
    path = workdir / f"fuzz-{name}.toml"
    path.write_text(dumps(data), encoding="utf-8")
    return path


def _check_loader(workdir, name, data):
    path = _write(workdir, name, data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings (e.g. an unstated reference axis) are allowed
        try:
            loaded = load_case(path)
        except ValueError as e:
            assert path.name in str(e), f"the error does not name the file: {e}"
            return
    assert_case_is_finite(loaded)


@fuzz_settings(100)
@given(case=extreme_cases())
def test_loader_extreme_numbers_are_refused_or_finite(workdir, case):
    _check_loader(workdir, *case)


@fuzz_settings(450)
@given(case=mutated_cases())
def test_loader_never_tracebacks_nor_returns_non_finite_numbers(workdir, case):
    name, data = case
    path = _write(workdir, name, data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # warnings (e.g. an unstated reference axis) are allowed
        try:
            loaded = load_case(path)
        except ValueError as e:
            assert path.name in str(e), f"the error does not name the file: {e}"
            return
    assert_case_is_finite(loaded)


def test_loader_fuzz_catches_what_it_should(workdir):
    # the fuzz is not vacuous: typical mutations are refused with the field named (and a typo suggested)
    data = copy.deepcopy(BASE["iabse-1.1a"])
    data["structure"]["frequncy_hz"] = data["structure"].pop("frequency_hz")
    with pytest.raises(ValueError, match=r"\[structure\] frequncy_hz = .*unknown key \(did you mean 'frequency_hz'"):
        load_case(_write(workdir, "iabse-1.1a", data))
    data = copy.deepcopy(BASE["iabse-1.1a"])
    data["deck"]["B"] = math.inf
    with pytest.raises(ValueError, match=r"fuzz-iabse-1.1a.toml: \[deck\] B = inf: must be finite"):
        load_case(_write(workdir, "iabse-1.1a", data))


# ------------------------------------------------------------------------------------------------
# The CLI, in-process
# ------------------------------------------------------------------------------------------------

FLAG_VALUES = {
    "--dt": ["nan", "inf", "-0.05", "0", "1e-300", "1e300", "2", "0.05"],
    "--duration": ["nan", "0", "-5", "1e300", "0.5"],
    "--U": ["nan", "-1", "inf", "1e300", "0", "12"],
    "--save-every": ["0", "-2", "3", "1000", "1"],
    "--node": ["-1", "5", "0"],
    "--max-record-mb": ["0", "nan", "-1", "1e-9", "inf"],
    "--stability": ["warn", "off", "error"],
}


@st.composite
def cli_calls(draw):
    name, data = draw(mutated_cases(names=("iabse-1.1a", "diana2013-fullscale")))
    flags = {"--dt": "0.05", "--duration": "0.5"}
    for flag in draw(st.lists(st.sampled_from(sorted(FLAG_VALUES)), max_size=3, unique=True)):
        flags[flag] = draw(st.sampled_from(FLAG_VALUES[flag]))
    return name, data, flags


@fuzz_settings(30)
@given(call=cli_calls())
def test_cli_exits_cleanly_on_mutated_cases_and_flags(workdir, call, capsys):
    name, data, flags = call
    path = _write(workdir, name, data)
    argv = ["simulate", str(path), "--json", *[x for kv in flags.items() for x in kv]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(argv)  # any exception fails the test: no traceback reaches the user
    out, err = capsys.readouterr()
    assert rc in (0, 1, 2), (argv, rc)
    assert "Traceback" not in err
    if rc == 2:
        assert path.name in err or any(f in err for f in flags) or "--" in err, err
        return
    res = json.loads(out.strip().splitlines()[-1], parse_constant=lambda c: pytest.fail(f"{c} in JSON: {out}"))
    assert res["status"] == "successful" if rc == 0 else res["status"] != "successful"
    for k in ("rms", "max"):
        assert all(v is not None and math.isfinite(v) for v in res[k].values()), res


# ------------------------------------------------------------------------------------------------
# Issue #30: the newer surfaces — data-file names, reliability specs, admittance tables, in-wind speeds
# ------------------------------------------------------------------------------------------------

_PATH_PARTS = st.sampled_from(["..", ".", "sub", "a.csv", "", "/", "etc", "passwd", "~", "x..y", " "])


@fuzz_settings(500)
@given(parts=st.lists(_PATH_PARTS, min_size=1, max_size=6), absolute=st.booleans())
def test_data_file_names_resolve_inside_or_are_refused(tmp_path_factory, parts, absolute):
    # a name from a case file resolves inside the case's folder, or is refused naming it (never a file outside)
    from jaxaero.io.paths import resolve_data_file

    base = pathlib.Path(tmp_path_factory.getbasetemp()) / "fuzz-paths" / "case"
    (base / "sub").mkdir(parents=True, exist_ok=True)
    name = ("/" if absolute else "") + "/".join(parts)
    try:
        p = resolve_data_file(base, name, "fuzz.toml [aero.static] file")
    except ValueError as e:
        assert "fuzz.toml [aero.static] file" in str(e) and repr(name) in str(e)
        return
    p.relative_to(base.resolve())  # inside the case's folder


_DIST_TEXT = st.one_of(
    st.builds(lambda k, a, b: f"{k}:{a},{b}", st.sampled_from(["normal", "lognormal", "gumbel", "weibull", "beta"]),
              st.sampled_from(["0.1", "0.278", "-1", "0", "nan", "inf", "x", "1e300"]),
              st.sampled_from(["0.008", "0", "-0.1", "nan", "2", ""])),
    st.sampled_from(["normal", "normal:1", ":,", ""]),
)
_SPEC = st.builds(lambda n, d, t: f"{n}={d}@{t}", st.sampled_from(["f_t", "g", "f_z", "U_wind", "1x"]), _DIST_TEXT,
                  st.sampled_from(["structure.frequency_hz[0]", "structure.frequency_hz[1]", "structure.modal_mass*",
                                   " structure.frequency_hz[1] "]))


@fuzz_settings(300)
@given(specs=st.lists(_SPEC, min_size=1, max_size=4))
def test_reliability_random_specs_are_refused_or_distinct(specs):
    # duplicate names or targets, bad distributions: a CLIError naming the flag; else distinct names and targets
    import argparse

    from jaxaero.cli._common import CLIError
    from jaxaero.cli.reliability import _inputs

    args = argparse.Namespace(case="iabse-1.1a", random=specs, wind="gumbel:45,5", wind_return=None,
                              return_period=50.0, cov=0.12, years=50.0)
    try:
        rv, targets = _inputs(args, None)
    except CLIError as e:
        assert "--random" in str(e) or "U_wind" in str(e)
        return
    norm = [t.replace(" ", "") for t in targets.values()]
    assert len(set(norm)) == len(norm) == len(specs)
    assert set(rv.names) == set(targets) | {"U_wind"}


_ADM_VALUE = st.sampled_from(["1.0", "0.5", "-0.3", "0", "1e200", "11", "9.9", "nan", "inf", "x"])


@fuzz_settings(120)
@given(rows=st.lists(st.tuples(st.sampled_from(["0.1", "0.5", "1.0", "2.0", "0", "-1", "nan"]), _ADM_VALUE,
                               _ADM_VALUE), min_size=1, max_size=5),
       convention=st.sampled_from(["amplitude", "squared"]))
def test_admittance_tables_are_refused_or_plausible(workdir, rows, convention):
    data = copy.deepcopy(BASE["kavrakov2017-cantilever"])
    data["aero"]["admittance"] = {"kind": "table", "file": "fuzz-adm.csv", "x": "K", "convention": convention,
                                  "extrapolation": "clamp"}
    if convention == "amplitude":
        data["aero"]["admittance"]["time_dependence"] = "exp(+iwt)"
        head = "K,Lw_re,Lw_im"
    else:
        head = "K,Lw,Mw"
    (workdir / "fuzz-adm.csv").write_text(head + "\n" + "".join(",".join(r) + "\n" for r in rows))
    path = _write(workdir, "adm", data)
    try:
        case = load_case(path)
    except ValueError as e:
        assert "fuzz-adm.csv" in str(e) or path.name in str(e), str(e)
        return
    table = case.admittance.admittance.table
    assert np.all(np.isfinite(np.asarray(table.values))) and np.all(np.abs(np.asarray(table.values)) <= 10.0)


@fuzz_settings(100)
@given(speeds=st.lists(st.sampled_from(["20", "nan", "-5", "0", "inf", "-0.5", "1e-300"]), min_size=1, max_size=4)
       .filter(lambda s: any(v in ("nan", "-5", "0", "inf", "-0.5") for v in s)))
def test_in_wind_speeds_outside_the_domain_exit_2(speeds, capsys):
    assert main(["flutter", "--speeds", *speeds]) == 2
    err = capsys.readouterr().err
    assert "--speeds" in err and "Traceback" not in err
