"""The package's layering: no import cycle among its modules (function-level imports
included), and every import goes to the same or a lower layer of docs/architecture.md."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "terl"

#: docs/architecture.md's layers, lowest first: a module may import from its own layer and
#: those below (longest matching name wins)
LAYERS = [
    ["terl._source", "terl._version", "terl._jit", "terl._exp"],
    ["terl.config", "terl.kinematics"],
    ["terl.kernel", "terl.seeding", "terl.adapters"],
    ["terl.envs"],
    ["terl.engine"],
    ["terl.experiments"],
    ["terl.agent", "terl.train"],
    ["terl.analysis"],
    ["terl.studies"],
    ["terl.cli", "terl"],
]


def modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(name: str, path: Path, known) -> dict[str, int]:
    """{module of the package imported anywhere in ``path`` (functions included): line}."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]

    def resolve(target):
        while target and target not in known:
            target = target.rpartition(".")[0]
        return target

    found = {}
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                head = package
                for _ in range(node.level - 1):
                    head = head.rpartition(".")[0]
                base = f"{head}.{base}" if base else head
            targets = [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for target in map(resolve, targets):
            if target and target != name:
                found.setdefault(target, node.lineno)
    return found


def graph():
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def layer(name: str) -> int:
    matches = [
        (len(prefix), rank)
        for rank, prefixes in enumerate(LAYERS)
        for prefix in prefixes
        if name == prefix or name.startswith(prefix + ".")
    ]
    assert matches, f"{name} has no layer in LAYERS"
    return max(matches)[1]


def cycles(edges) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b": 1}, "b": {}}) == []


def test_the_import_graph_sees_function_level_and_relative_imports():
    edges = graph()
    assert "terl.engine.icub" in edges["terl.engine.plants"]  # imported inside a method
    assert "terl.kernel.equations" in edges["terl.engine.planar"]  # from ..kernel.equations


def test_no_import_cycle_among_the_modules():
    assert cycles(graph()) == []


def test_every_import_goes_down_the_layers():
    upward = [
        f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)}) at line {line}"
        for a, targets in graph().items()
        for b, line in targets.items()
        if layer(b) > layer(a)
    ]
    assert upward == []


def test_the_config_imports_no_environment():
    assert not [b for b in graph()["terl.config"] if b.startswith("terl.envs")]


def test_the_numba_cache_key_covers_everything_compiled_code_can_reach():
    # D84: the cache is named by the hash of COMPILED_MODULES only, so that set must hold
    # every module with compiled code and everything those import, and be the layers up to
    # terl.engine (an edit of a module outside it then cannot leave stale machine code)
    from terl._source import PACKAGE_DIR, is_compiled_module

    known, edges = modules(), graph()
    compiled = {name for name, path in known.items() if is_compiled_module(path)}
    engine = layer("terl.engine")
    assert compiled == {name for name in known if name != "terl" and layer(name) <= engine}
    jitted = {name for name, path in known.items() if "@jit" in path.read_text()}
    assert jitted and jitted <= compiled
    assert {b for a in compiled for b in edges[a]} <= compiled
    assert PACKAGE_DIR == PACKAGE


@pytest.mark.slow  # a subprocess
def test_importing_terl_leaves_the_statistics_and_the_plots_unloaded():
    """``terl``'s public names load on first use (PEP 562): a lane's worker process or
    ``terl config`` does not import scipy.stats and matplotlib (~1.5 s here), and the names
    still resolve, ``terl.train`` to the function."""
    import subprocess
    import sys

    probe = (
        "import sys, terl; heavy = ('scipy.stats', 'matplotlib'); "
        "print([m for m in heavy if m in sys.modules]); "
        "import terl.train; print(callable(terl.train), terl.make_config.__module__); "
        "from terl import TERL, summary_table; print('scipy.stats' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:3] == ["[]", "True terl.experiments.protocols", "True"]
