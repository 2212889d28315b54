"""The import contract of the layered package (docs/concepts/design.md#layers), checked on the source.

Every module of ``jaxaero`` and ``identification`` is parsed with :mod:`ast`; *every* import counts —
module level, inside functions and methods, under ``if TYPE_CHECKING`` — and relative imports are
resolved against the importing module's package.  ``importlib.import_module("…")`` /
``__import__("…")`` with a literal name count too.  The layers:

* **core** (:data:`CORE`): never imports the app layer (:data:`APP`) nor ``identification``;
* **identification**: imports only the core (not the app layer);
* **app** (``jaxaero.io``, ``jaxaero.cli``, ``jaxaero.cases``, ``jaxaero.plotting``): may import anything;
* inside the core, the edges of :data:`FORBIDDEN_CORE_EDGES` are forbidden (each one closed a cycle
  hidden behind a function-local import before issue #12);
* ``jaxaero`` itself (its ``__init__``) is the façade of the core: it imports nothing at module level and
  names its lazily resolved entry points (PEP 562) in a literal table ``_LAZY`` (name → module).  The
  checker reads that table as imports of ``jaxaero``, so the façade obeys the core's rule, with one
  explicit exception, :data:`FACADE_APP_EXPORTS`; and ``from jaxaero import <lazy name>`` anywhere is
  counted as an import of the module that defines the name (so a core module cannot reach the app layer
  through the façade).

Every module must belong to exactly one layer, so a new top-level module has to be placed in the
contract before it can be imported anywhere.  The checker itself is shown to fail on synthetic sources
with a bad import (module-level, function-local and relative).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ("jaxaero", "identification")

# The core: top-level modules/subpackages of jaxaero ("jaxaero" itself is its __init__: no module-level import,
# lazy entry points only, see _LAZY below).
CORE = frozenset({
    "jaxaero", "jaxaero.conventions", "jaxaero._results", "jaxaero._roots", "jaxaero._validate", "jaxaero._tables",
    "jaxaero.structure", "jaxaero.aero", "jaxaero.wind", "jaxaero.forces", "jaxaero.integrate",
    "jaxaero.simulate", "jaxaero.ensemble", "jaxaero.buffeting", "jaxaero.flutter", "jaxaero.experiments",
    "jaxaero.motion", "jaxaero.kinematics", "jaxaero.reliability", "jaxaero.design",
    "jaxaero.linear_step", "jaxaero._batching", "jaxaero.xla_config", "jaxaero._repr", "jaxaero._progress",
    "jaxaero.stability",
})
APP = frozenset({"jaxaero.io", "jaxaero.cli", "jaxaero.cases", "jaxaero.plotting"})
IDENTIFICATION = "identification"

# Lazy re-exports of the façade that may name the app layer.  ``load_case`` is the first call of every
# case-file workflow (README quick start), so it belongs at the top level; resolving it only when the
# attribute is read keeps ``import jaxaero`` (and every core module) free of the app layer, and the façade
# is not part of the core's import graph (nothing in the core imports ``jaxaero`` itself; a core module
# writing ``from jaxaero import load_case`` is reported as importing ``jaxaero.io``).
FACADE_APP_EXPORTS = frozenset({"jaxaero.io.load_case"})

# (importer component, imported component): forbidden inside the core.
FORBIDDEN_CORE_EDGES = {
    ("jaxaero.forces", "jaxaero.flutter"): "forces is below flutter (mode-wise builders live in flutter/)",
    ("jaxaero.wind", "jaxaero.forces"): "wind is below forces (WindSample belongs to the wind layer)",
    ("jaxaero.conventions", "jaxaero.aero"): "conventions is the bottom of the core",
}


# ------------------------------------------------------------------------------------------------
# The checker
# ------------------------------------------------------------------------------------------------


def module_name(path: pathlib.Path, root: pathlib.Path = ROOT) -> str:
    """Dotted module name of a source file under ``root`` (``pkg/__init__.py`` → ``pkg``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    """Absolute name of ``from <level dots><target> import …`` written in ``module``."""
    if level == 0:
        return target or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    if level - 1 > len(base) - 1:
        raise ValueError(f"{module}: relative import beyond the top-level package (level {level})")
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(module: str, source: str, is_package: bool = False) -> list[tuple[int, str]]:
    """Every ``(line, absolute imported name)`` in ``source`` — anywhere in the tree, so function-local
    and conditional imports are included.  ``from X import a`` yields ``X.a`` (``a`` may be a
    submodule; :func:`component` maps it to its layer either way)."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            out += [(node.lineno, f"{base}.{a.name}" if a.name != "*" else base) for a in node.names]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                out.append((node.lineno, node.args[0].value))
        elif module == "jaxaero" and isinstance(node, ast.Assign) and _is_lazy_table(node):
            out += [(k.lineno, f"{v.value}.{k.value}") for k, v in zip(node.value.keys, node.value.values)]
    return out


def _is_lazy_table(node: ast.Assign) -> bool:
    """``_LAZY = {"name": "module", …}`` with literal strings only (anything else fails the contract test)."""
    if not any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets):
        return False
    d = node.value
    if not (isinstance(d, ast.Dict) and all(isinstance(x, ast.Constant) and isinstance(x.value, str)
                                            for x in [*d.keys, *d.values])):
        raise ValueError("jaxaero._LAZY must be a dict literal of strings (the contract reads it)")
    return True


def lazy_table(source: str) -> dict[str, str]:
    """The façade's ``_LAZY`` table (name → defining module) from the source of ``jaxaero/__init__.py``."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Assign) and _is_lazy_table(node):
            return {k.value: v.value for k, v in zip(node.value.keys, node.value.values)}
    return {}


LAZY = lazy_table((ROOT / "jaxaero" / "__init__.py").read_text(encoding="utf-8"))


def component(name: str) -> str | None:
    """The layer component of a dotted name: ``jaxaero.forces.base.X`` → ``jaxaero.forces``;
    ``identification.rational`` → ``identification``; a third-party name → None."""
    parts = name.split(".")
    if parts[0] == IDENTIFICATION:
        return IDENTIFICATION
    if parts[0] != "jaxaero":
        return None
    if len(parts) == 2 and parts[1] in LAZY:  # a lazy name of the façade: the module that defines it
        return component(LAZY[parts[1]])
    return "jaxaero" if len(parts) == 1 else f"jaxaero.{parts[1]}"


def layer(comp: str) -> str:
    if comp in CORE:
        return "core"
    if comp in APP:
        return "app"
    if comp == IDENTIFICATION:
        return "identification"
    raise KeyError(comp)


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """The contract violations of one module's source, as ``"module:line imports name (rule)"``."""
    src = component(module)
    out = []
    for line, name in imports_of(module, source, is_package):
        dst = component(name)
        if dst is None or dst == src:
            continue
        # "from jaxaero import flutter" names the component flutter, not jaxaero's __init__
        where = f"{module}:{line} imports {name}"
        try:
            ls, ld = layer(src), layer(dst)
        except KeyError as e:
            out.append(f"{where} (module {e.args[0]!r} is in no layer: add it to the contract)")
            continue
        if ls == "core" and ld != "core":
            if src == "jaxaero" and name in FACADE_APP_EXPORTS:
                continue
            out.append(f"{where} (core must not import the {ld} layer)")
        elif ls == "identification" and ld == "app":
            out.append(f"{where} (identification imports only the core)")
        elif (src, dst) in FORBIDDEN_CORE_EDGES:
            out.append(f"{where} ({FORBIDDEN_CORE_EDGES[src, dst]})")
    return out


def source_files():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def all_violations() -> list[str]:
    out = []
    for path in source_files():
        out += violations(module_name(path), path.read_text(encoding="utf-8"), path.name == "__init__.py")
    return out


def core_graph() -> dict[str, set[str]]:
    """Component → components it imports (all imports), inside the core."""
    g: dict[str, set[str]] = {}
    for path in source_files():
        mod = module_name(path)
        src = component(mod)
        if src not in CORE or src == "jaxaero":
            continue
        for _, name in imports_of(mod, path.read_text(encoding="utf-8"), path.name == "__init__.py"):
            dst = component(name)
            if dst in CORE and dst not in (src, "jaxaero"):
                g.setdefault(src, set()).add(dst)
    return g


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                out.append(sorted(scc))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


# ------------------------------------------------------------------------------------------------
# The contract on the real tree
# ------------------------------------------------------------------------------------------------


def test_every_module_is_in_a_layer():
    comps = {component(module_name(p)) for p in source_files()}
    unplaced = sorted(c for c in comps if c not in CORE | APP | {IDENTIFICATION})
    assert not unplaced, f"modules in no layer of the contract: {unplaced}"


def test_the_package_respects_the_layers():
    bad = all_violations()
    assert not bad, "imports against the layering:\n  " + "\n  ".join(bad)


def test_the_core_components_form_no_cycle():
    # invariant of a layered design: the component graph of the core is acyclic (a DAG), counting
    # function-local imports, so no cycle can hide behind a deferred import
    assert cycles(core_graph()) == []


# ------------------------------------------------------------------------------------------------
# The checker fails on violations (synthetic sources)
# ------------------------------------------------------------------------------------------------


def test_checker_resolves_relative_and_function_local_imports():
    src = "import numpy\nfrom . import base\ndef f():\n    from ..flutter import systems\n    import jaxaero.io\n"
    found = imports_of("jaxaero.forces.unsteady", src)
    assert found == [(1, "numpy"), (2, "jaxaero.forces.base"), (4, "jaxaero.flutter.systems"), (5, "jaxaero.io")]
    # in a package's __init__, one dot is the package itself
    assert imports_of("jaxaero.forces", "from .base import X\n", is_package=True) == [(1, "jaxaero.forces.base.X")]
    assert imports_of("jaxaero.cli.flutter", "from ..io import load_case\n") == [(1, "jaxaero.io.load_case")]
    with pytest.raises(ValueError, match="beyond the top-level"):
        imports_of("jaxaero.simulate", "from ... import x\n")


@pytest.mark.parametrize(
    ("module", "source", "rule"),
    [
        ("jaxaero.simulate", "from jaxaero.io import load_case\n", "core must not import the app layer"),
        ("jaxaero.simulate", "def f():\n    from .cli import main\n", "core must not import the app layer"),
        ("jaxaero.buffeting", "import identification.rational\n", "core must not import the identification"),
        ("jaxaero.forces.unsteady", "def g():\n    from ..flutter import DerivativeSystem\n",
         "forces is below flutter"),
        ("jaxaero.wind.stochastic", "from jaxaero.forces.base import WindSample\n", "wind is below forces"),
        ("jaxaero.conventions", "def h():\n    from .aero import derivatives\n", "bottom of the core"),
        ("identification.loops", "def r():\n    from jaxaero.io import read_csv_columns\n", "imports only the core"),
        ("jaxaero.flutter.roots", "import importlib\nm = importlib.import_module('jaxaero.cases')\n",
         "core must not import the app layer"),
        ("jaxaero.newthing", "import numpy\nfrom jaxaero import forces\n", "in no layer"),
    ],
)
def test_checker_reports_a_bad_import(module, source, rule):
    bad = violations(module, source)
    assert len(bad) == 1 and rule in bad[0] and bad[0].startswith(module + ":")


@pytest.mark.parametrize(
    ("module", "source"),
    [
        ("jaxaero.io.models", "from jaxaero.flutter import DerivativeSystem\nimport identification.rational\n"),
        ("jaxaero.cli.simulate", "from ..plotting import save_result_plot\nfrom ..io import load_case\n"),
        ("identification.rational", "from jaxaero.aero.rational import RationalFunctionApproximation\n"),
        ("jaxaero.flutter.modewise", "from ..forces.base import SumOfForces\n"),
        ("jaxaero.forces.registry", "from .quasi_steady import make_model\nimport numpy as np\n"),
    ],
)
def test_checker_accepts_allowed_imports(module, source):
    assert violations(module, source) == []


def test_cycle_finder_finds_a_hidden_cycle():
    g = {"jaxaero.a": {"jaxaero.b"}, "jaxaero.b": {"jaxaero.c"}, "jaxaero.c": {"jaxaero.a"}, "jaxaero.d": {"jaxaero.a"}}
    assert cycles(g) == [["jaxaero.a", "jaxaero.b", "jaxaero.c"]]
    assert cycles({"jaxaero.a": {"jaxaero.b"}}) == []


# ------------------------------------------------------------------------------------------------
# The façade (jaxaero/__init__.py): lazy entry points, read by the checker
# ------------------------------------------------------------------------------------------------


def test_the_facade_imports_nothing_at_module_level():
    # only __getattr__ imports (importlib, then the table's module); the table itself is checked above
    tree = ast.parse((ROOT / "jaxaero" / "__init__.py").read_text(encoding="utf-8"))
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert top == [], [ast.unparse(n) for n in top]
    assert LAZY and all(component(m) in CORE | APP for m in LAZY.values())
    app = sorted(f"{m}.{n}" for n, m in LAZY.items() if layer(component(m)) == "app")
    assert app == sorted(FACADE_APP_EXPORTS)


def test_checker_reads_the_lazy_table():
    src = '_LAZY = {"flutter_speed": "jaxaero.flutter", "read_case": "jaxaero.io"}\n'
    assert imports_of("jaxaero", src, is_package=True) == [(1, "jaxaero.flutter.flutter_speed"),
                                                            (1, "jaxaero.io.read_case")]
    bad = violations("jaxaero", src, is_package=True)
    assert len(bad) == 1 and "jaxaero.io.read_case" in bad[0] and "core must not import the app" in bad[0]
    assert violations("jaxaero", '_LAZY = {"load_case": "jaxaero.io"}\n', is_package=True) == []
    with pytest.raises(ValueError, match="dict literal"):
        imports_of("jaxaero", "_LAZY = dict(a='jaxaero.io')\n", is_package=True)


def test_a_core_module_cannot_reach_the_app_layer_through_the_facade():
    assert component("jaxaero.load_case") == "jaxaero.io"
    assert component("jaxaero.flutter_speed") == "jaxaero.flutter"
    bad = violations("jaxaero.simulate", "from jaxaero import load_case\n")
    assert len(bad) == 1 and "core must not import the app layer" in bad[0]
    bad = violations("jaxaero.forces.unsteady", "def f():\n    from .. import flutter_speed\n")
    assert len(bad) == 1 and "forces is below flutter" in bad[0]
    assert violations("jaxaero.flutter.roots", "from jaxaero import RESULTS\n") == []
