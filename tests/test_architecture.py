"""The package's shape: no import cycles, a layered core, no private reach-ins, documented API.

The import graph is read from the source with :mod:`ast` (every ``import``,
also those inside functions), for ``rkctl/`` and the generator in
``codegen/`` (installed as ``rkctl.codegen``).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CORE = ("rkctl.model", "rkctl.algebra", "rkctl.estimation", "rkctl.control", "rkctl.sim", "rkctl.loop", "rkctl.settings", "rkctl.plant",
        "rkctl.atomic")


def _module_name(path: Path) -> str:
    if path.is_relative_to(ROOT / "codegen"):
        rel = path.relative_to(ROOT / "codegen").with_suffix("")
        parts = ["rkctl", "codegen", *rel.parts]
    else:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources() -> dict[str, Path]:
    files = [*(ROOT / "rkctl").rglob("*.py"), *(ROOT / "codegen").rglob("*.py")]
    return {_module_name(p): p for p in files if "__pycache__" not in p.parts}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports (absolute and relative, at any depth of the file)."""
    tree = ast.parse(path.read_text())
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")
                up = up[: len(up) - (node.level - 1)]
                base = ".".join([*up, base] if base else up)
            if base == "codegen" or base.startswith("codegen."):
                base = "rkctl." + base
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        for t in targets:
            if t.startswith("codegen"):
                t = "rkctl." + t
            while t and t not in known:  # "from pkg import name": the module is pkg, or pkg.name if that is one
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def _graph() -> dict[str, set[str]]:
    src = _sources()
    known = set(src)
    return {n: _imports(n, p, known) for n, p in src.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> str:
    """The subpackage (or top-level module) a module belongs to: ``rkctl.control.fused`` -> ``rkctl.control``."""
    parts = module.split(".")
    return ".".join(parts[:2])


def _without_package_faces(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """Edges between layers; a package's ``__init__`` (its face) counts as its own layer."""
    out: dict[str, set[str]] = {}
    for v, ws in graph.items():
        for w in ws:
            a, b = _layer(v), _layer(w)
            if a != b and v != "rkctl" and w != "rkctl":
                out.setdefault(a, set()).add(b)
    return out


def test_no_module_import_cycles():
    cyc = _cycles(_graph())
    assert not cyc, f"import cycles between modules: {cyc}"


def test_no_cycles_between_subpackages():
    cyc = _cycles(_without_package_faces(_graph()))
    assert not cyc, f"import cycles between subpackages: {cyc}"


def test_the_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(g) == [["a", "b", "c"]]


def test_core_imports_neither_studies_nor_generator_nor_tools():
    g = _graph()
    bad = []
    for v, ws in g.items():
        if v.startswith(CORE):
            for w in ws:
                if w.startswith(("rkctl.studies", "rkctl.cli", "rkctl.codegen", "rkctl.runner")):
                    bad.append((v, w))
    assert not bad, f"the real-time core imports studies/cli/codegen: {bad}"


def test_generator_imports_only_the_core():
    g = _graph()
    bad = [(v, w) for v, ws in g.items() if v.startswith("rkctl.codegen") for w in ws
           if not w.startswith(("rkctl.codegen", *CORE))]
    assert not bad, f"the generator imports more than the core: {bad}"


def test_core_does_not_import_matplotlib():
    code = "import rkctl, rkctl.control, rkctl.estimation, rkctl.model, rkctl.sim, rkctl.loop, rkctl.runner; import sys; " \
           "assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_cli_start_up_imports_only_what_the_command_needs():
    """``rkctl --version`` and the parser of every command load none of the heavy libraries."""
    heavy = ("numpy", "casadi", "scipy", "control", "matplotlib", "dask", "distributed", "asyncua", "fmpy")
    code = ("import sys, rkctl.cli; rkctl.cli.parser(); import rkctl.control.registry, rkctl.runner.config; "
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r}); assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_lazy_package_faces_give_every_public_name():
    """The lazy faces (``rkctl``, ``rkctl.control``, ``rkctl.runner``) still give each name of ``__all__`` from its module."""
    import rkctl.control
    import rkctl.runner
    from rkctl.control.fused import FusedController
    from rkctl.runner.run import run_closed_loop

    for mod in (rkctl, rkctl.control, rkctl.runner):
        for name in mod.__all__:
            assert getattr(mod, name) is not None, f"{mod.__name__}.{name}"
    assert rkctl.control.FusedController is FusedController and rkctl.runner.run_closed_loop is run_closed_loop
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        rkctl.runner.nope  # noqa: B018


def test_top_level_has_at_most_12_modules():
    mods = [p.name for p in (ROOT / "rkctl").glob("*.py")]
    assert len(mods) <= 12, mods


def test_no_generic_top_level_codegen_package_is_installed():
    text = (ROOT / "pyproject.toml").read_text()
    packages = re.search(r"^packages = \[(.*?)\]", text, re.S | re.M).group(1)
    assert '"codegen"' not in packages and '"rkctl.codegen"' in packages


_PRIVATE = re.compile(r"\b(?!self\b|cls\b|_\w*\b)([a-z]\w*)\._[a-z]\w*")


def test_no_module_reads_another_objects_private_attributes():
    """``obj._field`` only on ``self``/``cls``; module-private helpers (``mod._x``) are not used across files either."""
    hits = []
    for name, path in _sources().items():
        for i, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#")[0]
            code = re.sub(r"(\"[^\"]*\"|'[^']*')", "", code)
            for m in _PRIVATE.finditer(code):
                if m.group(1) in ("os", "sys", "ca", "np", "math", "struct", "tr", "casadi"):
                    continue  # library internals are not ours to police here
                hits.append(f"{path.relative_to(ROOT)}:{i}: {m.group(0)}")
    assert not hits, "private reach-ins:\n" + "\n".join(hits)


def test_manifest_json_is_read_only_inside_the_manifest_module():
    hits = []
    for name, path in _sources().items():
        if name == "rkctl.model.manifest":
            continue
        for i, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"\.(raw|document)\b", line):
                hits.append(f"{path.relative_to(ROOT)}:{i}")
    assert not hits, hits


# --------------------------------------------------------------------------- docstrings (python-control style)
_FACES = ("rkctl", "rkctl.model", "rkctl.algebra", "rkctl.estimation", "rkctl.control", "rkctl.sim", "rkctl.settings", "rkctl.loop",
          "rkctl.runner", "rkctl.plant", "rkctl.baselines", "rkctl.rig", "rkctl.engine", "rkctl.batch", "rkctl.analysis",
          "rkctl.record", "rkctl.metrics")
#: Physical arguments: their docstring entry must give a unit in brackets.
_PHYSICAL = {"x", "x0", "x_hat", "u", "u_init", "u_prev", "m", "z", "y", "r_preview", "theta", "theta0", "Q", "R", "P0", "lam", "Ts", "t"}


def _public_callables():
    for face in _FACES:
        mod = importlib.import_module(face)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{face}.{name}", obj


def _documented(doc: str, arg: str) -> str | None:
    """The docstring entry of ``arg`` (NumPy style: ``arg : type`` or ``a, arg`` on a line, then text)."""
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        head = line.strip().split(":")[0]
        names = [n.strip() for n in head.split(",")]
        if arg in names and (":" in line or line.strip() == head):
            return "\n".join(lines[i: i + 4])
    return None


@pytest.mark.parametrize("qualname,obj", list(_public_callables()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_api_is_documented_with_units(qualname, obj):
    doc = inspect.getdoc(obj)
    assert doc, f"{qualname} has no docstring"
    target = obj.__init__ if inspect.isclass(obj) and "__init__" in vars(obj) else obj
    if inspect.isclass(obj) and inspect.isclass(target):
        return
    try:
        params = list(inspect.signature(target).parameters.values())
    except (TypeError, ValueError):
        return
    missing, no_unit = [], []
    for p in params:
        if p.name in ("self", "cls") or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name.startswith("_"):
            continue
        entry = _documented(doc, p.name)
        if entry is None:
            missing.append(p.name)
        elif p.name in _PHYSICAL and "[" not in entry:
            no_unit.append(p.name)
    assert not missing, f"{qualname}: arguments not documented: {missing}"
    assert not no_unit, f"{qualname}: physical arguments without a [unit]: {no_unit}"


def test_the_docstring_check_catches_an_undocumented_argument():
    def f(x, gain):
        """Do a thing.

        Parameters
        ----------
        x : float
            A state.
        """

    assert _documented(inspect.getdoc(f), "gain") is None
    assert "[" not in _documented(inspect.getdoc(f), "x")


# --------------------------------------------------------------------------- size and hygiene of the code
def _code_files() -> list[Path]:
    return [p for p in [*(ROOT / "rkctl").rglob("*.py"), *(ROOT / "codegen").rglob("*.py")] if "__pycache__" not in p.parts]


def test_no_module_of_the_package_is_over_500_lines():
    long = [f"{p.relative_to(ROOT)}: {n}" for p in (ROOT / "rkctl").rglob("*.py") if (n := len(p.read_text().splitlines())) > 500]
    assert not long, long


def test_no_function_is_over_80_lines():
    long = []
    for p in _code_files():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 80:
                long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, long


def test_tests_read_no_private_attributes_of_other_objects():
    hits = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            code = re.sub(r"(\"[^\"]*\"|'[^']*')", "", line.split("#")[0])
            for m in _PRIVATE.finditer(code):
                if m.group(1) not in ("os", "sys", "ca", "np", "math", "struct", "tr", "casadi", "re"):
                    hits.append(f"{path.name}:{i}: {m.group(0)}")
    assert not hits, hits


_HISTORY = re.compile(r"\b[Ii]ssues? \d+")


def test_code_cites_docs_not_history_or_files_outside_the_repository():
    """No history narration ("issue" and a number) and no spec file outside the repository (docs/assumptions.md holds the project's decisions) in code, Makefile or tests."""
    files = [*_code_files(), *(ROOT / "tests").glob("*.py"), ROOT / "Makefile", ROOT / "pyproject.toml", *(ROOT / "bench").glob("*.py"),
             *(ROOT / "embedded").rglob("*.[ch]"), *(ROOT / "tools").glob("*.py")]
    spec = "SPEC" + ".md"
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in files for i, line in enumerate(p.read_text().splitlines(), 1)
            if _HISTORY.search(line) or spec in line]
    assert not hits, hits
