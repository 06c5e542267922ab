"""The package's layering, checked on the source: each layer imports only from the layers it is allowed to
(imports inside functions included), no import cycle, and no private name used across modules."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.cycles import cycles

SRC = Path(__file__).resolve().parents[1] / "src" / "unimarch"
_BASE = {"errors", "validate", "extras", "atomic"}
#: What each layer may import besides itself (DEVELOPERS.md). Sets, not a rank: ``live`` runs in the real-time
#: controller processes, so it must not load ``study`` or ``viz`` (matplotlib, pyarrow); only ``sim`` reaches
#: the compiled kernels (``sim.kernels``), the others go through ``unimarch.sim.engine``.
ALLOWED = {
    "errors": set(),
    "atomic": set(),
    "validate": {"errors"},
    "extras": {"errors"},
    "model": _BASE,
    "sim.kernels": {"model", "sim"},
    "sim": _BASE | {"model", "sim.kernels"},
    "theory": _BASE | {"model", "sim"},
    "config": _BASE | {"model", "sim", "theory"},
    "viz": _BASE | {"model", "sim", "theory", "config"},
    "study": _BASE | {"model", "sim", "theory", "config", "viz"},
    "live": _BASE | {"model", "sim", "theory", "config"},
    "cli": _BASE | {"model", "sim", "theory", "config", "viz", "study", "live"},
    "__main__": {"cli"},
}
#: Packages the real-time controller processes must not load (``unimarch live control``/``emulate``).
NOT_IN_REAL_TIME = ("matplotlib", "pyarrow", "dask", "sympy")


def _modules() -> dict[str, Path]:
    out = {}
    for file in SRC.rglob("*.py"):
        parts = file.relative_to(SRC).with_suffix("").parts
        name = ".".join(p for p in parts if p != "__init__")
        out[name] = file
    return out


MODULES = _modules()


def _resolve(module: str, node: ast.ImportFrom | ast.Import, is_package: bool) -> list[tuple[str, list[str]]]:
    """``(imported unimarch module, names)`` pairs of an import statement in ``module``."""
    if isinstance(node, ast.Import):
        return [
            (a.name.removeprefix("unimarch.").removeprefix("unimarch"), [])
            for a in node.names
            if a.name == "unimarch" or a.name.startswith("unimarch.")
        ]
    if node.level == 0:
        if not (node.module or "").startswith("unimarch"):
            return []
        base = node.module.removeprefix("unimarch").lstrip(".")
    else:
        package = module.split(".") if is_package else module.split(".")[:-1]
        package = package[: len(package) - (node.level - 1)] if node.level > 1 else package
        base = ".".join([*package, node.module] if node.module else package)
    names = [a.name for a in node.names]
    out = []
    for name in names:  # "from . import x" imports a module x when there is one
        sub = f"{base}.{name}" if base else name
        out.append((sub, []) if sub in MODULES else (base, [name]))
    return out


def _imports() -> dict[str, list[tuple[str, list[str], int]]]:
    graph = {}
    for module, file in MODULES.items():
        tree = ast.parse(file.read_text())
        edges = []
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for target, names in _resolve(module, node, file.name == "__init__.py"):
                    edges.append((target, names, node.lineno))
        graph[module] = edges
    return graph


GRAPH = _imports()


def _layer(module: str) -> str:
    if module == "sim.kernels" or module.startswith("sim.kernels."):
        return "sim.kernels"
    return module.split(".")[0] if module else ""


def test_every_module_belongs_to_a_layer():
    unknown = sorted(m for m in MODULES if m and _layer(m) not in ALLOWED)
    assert not unknown, f"modules outside the layers {sorted(ALLOWED)}: {unknown}"


def test_each_layer_imports_only_from_the_layers_it_is_allowed_to():
    bad = []
    for module, edges in GRAPH.items():
        if not module:  # the top-level package re-exports from every layer, lazily
            continue
        own = _layer(module)
        for target, _names, line in edges:
            if target and _layer(target) != own and _layer(target) not in ALLOWED[own]:
                bad.append(f"{module}:{line} imports {target}")
    assert not bad, "imports a layer may not make:\n" + "\n".join(bad)


def test_the_allowed_sets_have_no_cycle():
    # sim.kernels reads sim.result's constants and sim drives the kernels: one layer in two parts (the module
    # graph itself has no cycle: test_no_import_cycles)
    edges = {a: {b for b in bs if {a, b} != {"sim", "sim.kernels"}} for a, bs in ALLOWED.items()}
    state: dict[str, int] = {}

    def visit(layer, path):
        assert state.get(layer) != 1, f"the allowed sets form a cycle: {' -> '.join((*path, layer))}"
        if state.get(layer) == 2:
            return
        state[layer] = 1
        for target in edges[layer]:
            visit(target, (*path, layer))
        state[layer] = 2

    for layer in edges:
        visit(layer, ())


def test_the_real_time_processes_load_no_study_viz_or_heavy_packages():
    import subprocess
    import sys

    code = (
        "import sys, unimarch.cli.main, unimarch.live.controller, unimarch.live.emulator, unimarch.live.process; "
        "print(sorted({m.split('.')[0] if not m.startswith('unimarch.') else '.'.join(m.split('.')[:2]) "
        "for m in sys.modules}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = set(ast.literal_eval(out))
    assert not loaded & {*NOT_IN_REAL_TIME, "unimarch.study", "unimarch.viz"}, sorted(loaded)


def test_no_import_cycles():
    graph = {m: {t for t, _n, _l in e if t in MODULES and t != m and t} for m, e in GRAPH.items() if m}
    found = [sorted(c) for c in cycles(graph)]
    assert not found, f"import cycles: {found}"


def test_the_cycle_finder_sees_a_cycle_and_a_self_loop_and_nothing_in_a_tree():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []
    assert sorted(map(sorted, cycles({"a": ["b"], "b": ["a", "c"], "c": ["c"], "d": ["a"]}))) == [["a", "b"], ["c"]]


def test_no_private_name_is_imported_across_modules():
    bad = []
    for module, edges in GRAPH.items():
        for target, names, line in edges:
            if target != module:
                bad += [
                    f"{module}:{line} imports {target}.{n}"
                    for n in names
                    if n.startswith("_") and not n.startswith("__")
                ]
            if target.split(".")[-1].startswith("_") and target != module:
                bad.append(f"{module}:{line} imports the private module {target}")
    assert not bad, "\n".join(bad)


def test_no_private_attribute_of_another_module_is_used():
    bad = []
    for module, file in MODULES.items():
        tree = ast.parse(file.read_text())
        aliases = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                for target, _names in _resolve(module, node, file.name == "__init__.py"):
                    if target in MODULES and target != module:
                        aliases |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Import):
                aliases |= {a.asname or a.name.split(".")[0] for a in node.names if a.name.startswith("unimarch")}
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                bad.append(f"{module}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("heavy", ["scipy", "matplotlib", "numba", "sympy"])
def test_importing_the_package_and_its_api_stays_light(heavy):
    import subprocess
    import sys

    code = (
        "import sys, unimarch; unimarch.load_preset; unimarch.simulate; unimarch.compute_metrics; "
        f"print('{heavy}' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
