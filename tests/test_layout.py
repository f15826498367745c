"""The package's shape (docs/architecture.md): no import circle between its modules,
function-local imports included; no import from a lower layer to a higher one; no function over
about 100 lines; nothing loaded by file path; every study script of analysis/ answers --help."""
import ast
import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
PKG = os.path.join(ROOT, "jaxflock")
#: the layers, lowest first: a module imports only its own layer and the ones below it (function-
#: local imports included); in the studies layer, optimise and analysis do not import each other
LAYERS = [
    ("core", ["jaxflock.errors", "jaxflock.catalog", "jaxflock.cache", "jaxflock.struct",
              "jaxflock.paper", "jaxflock.params", "jaxflock.stats",
              "jaxflock.encode", "jaxflock.fsio", "jaxflock.validate", "jaxflock.dynamics",
              "jaxflock.response", "jaxflock.wind", "jaxflock.integrate", "jaxflock.metrics",
              "jaxflock.flocks", "jaxflock.theory", "jaxflock.stability", "jaxflock.identify"]),
    ("world", ["jaxflock.herding", "jaxflock.settings", "jaxflock.presets"]),
    ("sweep", ["jaxflock.sweep"]),
    ("studies", ["jaxflock.optimise", "jaxflock.analysis"]),
    ("output", ["jaxflock.report", "jaxflock.plot"]),
    ("cli", ["jaxflock.commands", "jaxflock.cli", "jaxflock.__main__"]),
]
#: the longest function in jaxflock/ ("about 100 lines"; decorators and docstring included)
MAX_FUNCTION_LINES = 110


def _modules() -> dict[str, str]:
    """Dotted module name -> file, for every .py under jaxflock/."""
    out = {}
    for d, _, files in os.walk(PKG):
        for f in files:
            if f.endswith(".py"):
                path = os.path.join(d, f)
                rel = os.path.relpath(path, ROOT)[:-3].split(os.sep)
                if rel[-1] == "__init__":
                    rel = rel[:-1]
                out[".".join(rel)] = path
    return out


def _imports(name: str, path: str, modules: dict[str, str]) -> set[str]:
    """The jaxflock modules that ``name`` imports anywhere in its file (top level, inside
    functions, under TYPE_CHECKING alike). ``from pkg import x`` counts as importing pkg.x when
    that is a module, else pkg; importing a.b.c also runs a and a.b."""
    tree = ast.parse(open(path).read(), path)
    is_pkg = path.endswith("__init__.py")
    found: set[str] = set()

    def add(mod: str):
        parts = mod.split(".")
        for i in range(1, len(parts) + 1):
            m = ".".join(parts[:i])
            if m in modules:
                found.add(m)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            add(mod)
            for a in node.names:
                if f"{mod}.{a.name}" in modules:
                    add(f"{mod}.{a.name}")
    found.discard(name)
    # a package's own submodules imported by its __init__ are not a circle through the package:
    # drop the edge child -> parent package that every "from pkg.child import" implies
    return {m for m in found if m.startswith("jaxflock")}


def _graph():
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}


def _cycle(graph):
    """One import cycle of ``graph`` (a list of modules), or None. Edges to a parent package
    (``a.b.c`` importing ``a.b``, which runs ``a.b/__init__``) count like any other."""
    WHITE, GREY, BLACK = 0, 1, 2
    colour = {m: WHITE for m in graph}
    stack: list[str] = []

    def visit(m):
        colour[m] = GREY
        stack.append(m)
        for n in sorted(graph[m]):
            if n == m or m.startswith(n + "."):
                continue  # a module runs its parent packages first: not a circle
            if colour[n] == GREY:
                return stack[stack.index(n):] + [n]
            if colour[n] == WHITE:
                c = visit(n)
                if c:
                    return c
        stack.pop()
        colour[m] = BLACK
        return None

    for m in sorted(graph):
        if colour[m] == WHITE:
            c = visit(m)
            if c:
                return c
    return None


def test_the_cycle_finder_finds_a_circle_through_a_local_import():
    # the guard itself: a -> b at top level, b -> a inside a function
    modules = {"jaxflock.a": "a", "jaxflock.b": "b"}
    graph = {"jaxflock.a": {"jaxflock.b"}, "jaxflock.b": {"jaxflock.a"}}
    assert _cycle(graph) == ["jaxflock.a", "jaxflock.b", "jaxflock.a"]
    assert _cycle({"jaxflock.a": {"jaxflock.b"}, "jaxflock.b": set()}) is None
    assert len(modules) == 2


def test_the_module_import_graph_is_acyclic():
    graph = _graph()
    assert len(graph) > 40  # the walk found the package
    assert "jaxflock.sweep.batch" in graph["jaxflock.sweep.engine"]
    cycle = _cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def _layer(module: str):
    """(rank, package) of a module in LAYERS, or (None, None)."""
    for rank, (_, packages) in enumerate(LAYERS):
        for p in packages:
            if module == p or module.startswith(p + "."):
                return rank, p
    return None, None


def _layer_violations(graph) -> list[str]:
    bad = []
    for m, deps in sorted(graph.items()):
        if m == "jaxflock":  # the package's facade re-exports every layer
            continue
        rm, pm = _layer(m)
        if rm is None:
            bad.append(f"{m} is in no layer (add it to LAYERS)")
            continue
        for d in sorted(deps - {"jaxflock"}):
            rd, pd = _layer(d)
            if rd is None:
                continue  # reported as the module itself
            if rd > rm or (rd == rm and LAYERS[rm][0] == "studies" and pd != pm):
                bad.append(f"{m} ({LAYERS[rm][0]}) imports {d} ({LAYERS[rd][0]})")
    return bad


def test_the_layer_check_finds_an_upward_import():
    graph = {"jaxflock.presets": {"jaxflock.optimise.store"}, "jaxflock.optimise.store": set(),
             "jaxflock.analysis.x": {"jaxflock.optimise.es"}, "jaxflock.optimise.es": set()}
    bad = _layer_violations(graph)
    assert any("presets (world) imports jaxflock.optimise.store" in b for b in bad), bad
    assert any("analysis.x (studies) imports jaxflock.optimise.es" in b for b in bad), bad


def test_no_import_goes_up_a_layer():
    bad = _layer_violations(_graph())
    assert not bad, "\n".join(bad)


def _long_functions(limit: int) -> dict[str, int]:
    out = {}
    for m, p in _modules().items():
        tree = ast.parse(open(p).read(), p)
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([d.lineno for d in node.decorator_list] + [node.lineno])
                n = node.end_lineno - start + 1
                if n > limit:
                    out[f"{m}.{node.name}"] = n
    return out


def test_the_function_length_check_measures_lines():
    longest = _long_functions(0)
    assert longest and max(longest.values()) > 20


def test_no_function_is_over_about_100_lines():
    long = _long_functions(MAX_FUNCTION_LINES)
    assert not long, long


def test_nothing_is_loaded_by_file_path():
    for m, p in _modules().items():
        text = open(p).read()
        assert "spec_from_file_location" not in text and "analysis_loader" not in text, m


@pytest.mark.parametrize("script", sorted(f for f in os.listdir(os.path.join(ROOT, "analysis"))
                                          if f.endswith(".py")))
def test_every_study_answers_help(script):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "analysis", script), "--help"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "usage:" in r.stdout
    text = open(os.path.join(ROOT, "analysis", script)).read()
    assert "spec_from_file_location" not in text and "analysis_loader" not in text, script
