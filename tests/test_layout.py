"""The package's layout is the pipeline (issue: redesign): no module imports one of a later
stage, and no two modules import each other, directly or round a loop. Read from the source
with `ast` (imports inside functions count too)."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lumiscape"
#: The stages in the order data flows through them (the top-level modules errors and
#: reference serve every stage; output writes what the render stage made).
STAGES = ["errors", "reference", "scene", "sky", "box", "culling", "gpu", "render", "output", "studies", "cli"]


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] in ("__init__", "__main__"):
            parts = parts[:-1]
        yield "lumiscape." + ".".join(parts) if parts else "lumiscape", path


def _imports(path):
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.startswith("lumiscape"):
            out.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{path}: relative import (the layout test reads absolute ones)")
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("lumiscape")}
    return out


def _stage(module):
    parts = module.split(".")
    return STAGES.index(parts[1]) if len(parts) > 1 and parts[1] in STAGES else None


def test_every_module_belongs_to_a_stage():
    for module, path in _modules():
        if module in ("lumiscape", "lumiscape.shaders"):
            continue
        assert _stage(module) is not None, f"{path}: not in a stage of {STAGES}"


def test_no_module_imports_a_later_stage():
    wrong = []
    for module, path in _modules():
        here = _stage(module)
        if here is None:
            continue
        for imported in _imports(path):
            there = _stage(imported)
            if there is not None and there > here:
                wrong.append(f"{module} imports {imported}")
    assert not wrong, wrong


def test_no_import_cycles():
    known = dict(_modules())
    graph = {m: {i for i in _imports(p) if i in known and i != m} for m, p in known.items()}
    # a package's __init__ re-exporting its modules is not a cycle of the modules
    graph = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in graph.items()}
    state, cycles = {}, []

    def visit(m, trail):
        state[m] = "open"
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                cycles.append(" -> ".join(trail[trail.index(n):] + [n]))
            elif n not in state:
                visit(n, trail + [n])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles
