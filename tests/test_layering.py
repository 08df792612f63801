"""The package layout is the pipeline: a stage imports only ir/ and the stages before it.

The walk reads every import in every module (function-level ones too, since a lazy
import is still a dependency) and reports imports against the stage order and
cycles between modules.
"""

import ast
import shutil
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "lagrange2c"

# Each stage may import the stages listed before it, never one after it.
STAGES = [
    ("errors", "fileio", "budget"),  # foundation: exceptions, file I/O, symbolic time budgets
    ("ir",),
    ("front",),
    ("derive",),
    ("continuum",),
    ("differentiate",),  # derivatives of the derived passes, before they are optimised
    ("optimise",),
    ("emit",),
    ("run",),
    ("api",),  # the facade: spec -> derivation -> C -> compiled model
    ("simulate",),
    ("parallel",),  # MPI runs of the scenes: a distributed integrator under simulate's driver
    ("verify",),  # golden files cover what `emit --integrator` adds, which simulate builds
    ("studies",),
    ("cli",),
]
RANK = {name: i for i, names in enumerate(STAGES) for name in names}


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, module: str) -> set[str]:
    """Every lagrange2c module that `module` imports, as dotted names."""
    is_pkg = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + is_pkg]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module
            found.add(src)
            found |= {f"{src}.{a.name}" for a in node.names}  # `from pkg import submodule`
    return {name for name in found if name.split(".")[0] == "lagrange2c"}


def stage_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None  # the root package has no stage


def layering_violations(root: Path = PACKAGE) -> list[str]:
    modules = {module_name(p, root): p for p in root.rglob("*.py")}
    # a module's own ancestor packages run first anyway, and the root's imports are its lazy facade
    graph = {m: {t for t in imports_of(p, m) if t in modules and not m.startswith(t + ".")}
             if m != "lagrange2c" else set() for m, p in modules.items()}
    problems = []
    for module, targets in sorted(graph.items()):
        own = stage_of(module)
        if own is None:  # lagrange2c/__init__: the lazy facade over api
            continue
        if own not in RANK:
            problems.append(f"{module}: stage {own!r} is not in the stage order")
            continue
        for target in sorted(targets):
            theirs = stage_of(target)
            if theirs is not None and RANK.get(theirs, len(STAGES)) > RANK[own]:
                problems.append(f"{module} imports {target}: {theirs} comes after {own}")
    problems += [f"import cycle: {' -> '.join(c)}" for c in cycles(graph)]
    return problems


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_stage_imports_only_the_stages_before_it_and_no_module_is_in_a_cycle():
    assert layering_violations() == []


@pytest.fixture
def planted(tmp_path):
    copy = tmp_path / "lagrange2c"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def test_an_ir_module_that_imports_the_cli_is_reported(planted):
    with open(planted / "ir" / "symbols.py", "a") as f:
        f.write("\n\ndef _late():\n    from lagrange2c.cli import main\n    return main\n")
    assert any("lagrange2c.ir.symbols imports lagrange2c.cli" in p for p in layering_violations(planted))


def test_two_modules_of_one_stage_that_import_each_other_are_reported(planted):
    with open(planted / "front" / "kernels.py", "a") as f:
        f.write("\nfrom lagrange2c.front import spec as _spec  # noqa\n")
    problems = layering_violations(planted)
    assert any(p.startswith("import cycle:") and "lagrange2c.front.kernels" in p for p in problems)


def test_a_stage_missing_from_the_order_is_reported(planted):
    (planted / "gpu").mkdir()
    (planted / "gpu" / "__init__.py").write_text("")
    assert "lagrange2c.gpu: stage 'gpu' is not in the stage order" in layering_violations(planted)


# The one module of emit/ that may use regular expressions: it cleans user text for C
# comments and strings.  Everything else the emitter decides from the IR, never by a
# pattern over the C it printed.
REGEX_ALLOWED = {Path("csafe.py")}


def imports_re(source: str) -> bool:
    """Whether a module's source imports the `re` module (anywhere, under any alias)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "re" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] == "re":
            return True
    return False


def test_no_module_of_emit_but_csafe_imports_re():
    emit = PACKAGE / "emit"
    users = sorted(p.relative_to(emit) for p in emit.rglob("*.py") if imports_re(p.read_text()))
    assert [p for p in users if p not in REGEX_ALLOWED] == []
    assert users == sorted(REGEX_ALLOWED)  # (the scan sees csafe's own import: it can fail)


@pytest.mark.parametrize("source", [
    "import re\n", "import os, re as _re\n", "from re import compile\n", "def f():\n    import re.sre_parse\n",
])
def test_a_module_that_imports_re_is_flagged(source):
    assert imports_re(source)


@pytest.mark.parametrize("source", ["import regex_free\n", "from lagrange2c.emit import csafe\n", "x = 're'\n"])
def test_a_module_that_does_not_import_re_is_not_flagged(source):
    assert not imports_re(source)
