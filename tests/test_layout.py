"""The package's layout is the pipeline (issue: redesign): no module imports one of a later
stage, and no two modules import each other, directly or round a loop. Read from the source
with `ast` (imports inside functions count too)."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lumiscape"
#: The stages in the order data flows through them (the top-level modules errors, arrays,
#: threads and reference serve every stage; output writes what the render stage made).
STAGES = ["errors", "arrays", "threads", "reference", "scene", "sky", "box", "culling", "gpu", "render", "output", "studies", "cli"]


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


SHADERS = Path(__file__).resolve().parents[1] / "shaders"


def _code(text):
    """GLSL without its comments."""
    import re

    return re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)


def test_shaders_spell_out_no_shared_constant():
    """Values that Python and the shaders share come from lumiscape.gpu.constants as #defines:
    no shader writes a binding, a work-group size or a per-volume array length as a number, nor
    the value of a shared float or block size (the 8 corners of a box and the 3 corners of a
    triangle are geometry, not settings)."""
    import re

    from lumiscape.gpu.constants import SHADER_DEFINES

    floats = {v for v in SHADER_DEFINES.values() if isinstance(v, float)}
    sizes = {v for k, v in SHADER_DEFINES.items() if isinstance(v, int) and not isinstance(v, bool)
             and not k.startswith("BINDING") and v > 3 and v != 8}
    wrong = []
    for path in sorted(SHADERS.glob("*.*")):
        if path.suffix == ".py":
            continue
        # switch labels, output locations and constant subscripts (an element, not a size)
        raw = _code(path.read_text())
        code = re.sub(r"\bcase\s+\d+\s*:|location\s*=\s*\d+|(?<=\w)\[\s*\d+\s*\]", "", raw)
        for pattern, what in ((r"binding\s*=\s*\d", "a numbered binding"), (r"local_size_[xyz]\s*=\s*\d", "a numbered work-group size"),
                              (r"uniform\s+\w+\s+\w+\s*\[\s*\d+\s*\]", "a numbered uniform array")):
            wrong += [f"{path.name}: {what}: {m.group(0)!r}" for m in re.finditer(pattern, raw)]
        for literal in re.finditer(r"(?<![\w.])(\d+\.?\d*(?:[eE][-+]?\d+)?)(u?)(?![\w.])", code):
            text = literal.group(1)
            value = float(text)
            if ("." in text or "e" in text.lower()) and value in floats:
                wrong.append(f"{path.name}: the shared value {text}")
            elif "." not in text and "e" not in text.lower() and int(value) in sizes:
                wrong.append(f"{path.name}: the shared size {text}{literal.group(2)}")
    assert not wrong, wrong
