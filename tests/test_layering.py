"""The layout is the architecture: imports run one way, down the layers, and never in a circle.

The layers, from the bottom: ``hydraulics`` (the circuit), ``observer`` (the linear model and
the predictive observer, which reads the shared parameter set), then the rooms of
``skidsteer``: ``signals`` (the signal table every layer above looks down to), ``machine``,
``run``, ``records``, ``views``, ``studies``, ``env`` (environments that step the run loop
from outside; nothing below imports them), ``cli``. A module may import its own layer and
the layers below it; imports inside functions count too. ``skidsteer/__init__.py`` is the
package face: it names the public API and loads it on first use, so no module imports it,
except for the version.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    "hydraulics",
    "observer",
    "skidsteer.signals",
    "skidsteer.machine",
    "skidsteer.run",
    "skidsteer.records",
    "skidsteer.views",
    "skidsteer.studies",
    "skidsteer.env",
    "skidsteer.cli",
)
FACE = "skidsteer"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int | None:
    """The index of the layer ``module`` belongs to (the longest matching prefix), or None
    for the face and for modules outside the project."""
    best = None
    for i, layer in enumerate(LAYERS):
        if module == layer or module.startswith(layer + "."):
            if best is None or len(layer) > len(LAYERS[best]):
                best = i
    return best


def imports_of(path: Path, modules: set[str]) -> list[tuple[int, str]]:
    """(line, module) of every project import in ``path``: ``from a import b`` counts as
    ``a.b`` where that is a module of the project, else as ``a``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                version = sub == f"{FACE}.__version__"
                out.append((node.lineno, sub if sub in modules or version else node.module))
    return [(line, m) for line, m in out if m.split(".")[0] in ("hydraulics", "observer", FACE)]


def project_modules(root: Path = ROOT) -> dict[str, Path]:
    files = itertools.chain.from_iterable(
        (root / top).rglob("*.py") for top in ("hydraulics", "observer", "skidsteer")
    )
    return {module_name(p, root): p for p in files}


def violations(modules: dict[str, Path], root: Path = ROOT) -> list[str]:
    names = set(modules)
    bad = []
    for name, path in sorted(modules.items()):
        mine = layer_of(name)
        for line, target in imports_of(path, names):
            if name == FACE:
                continue  # the face names the API of every layer
            where = f"{path.relative_to(root)}:{line} imports {target}"
            if target == f"{FACE}.__version__":
                continue
            if target == FACE:
                bad.append(f"{where}: the face (skidsteer/__init__.py) is not imported")
                continue
            theirs = layer_of(target)
            if theirs is not None and mine is not None and theirs > mine:
                bad.append(f"{where}: {LAYERS[theirs]} lies above {LAYERS[mine]}")
    return bad


def circles(modules: dict[str, Path]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan)."""
    names = set(modules)
    graph = {
        n: sorted({t for _, t in imports_of(p, names) if t in names and t != n})
        for n, p in modules.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_module_lies_in_a_layer():
    assert [m for m in project_modules() if m != FACE and layer_of(m) is None] == []


def test_imports_run_down_the_layers():
    assert violations(project_modules()) == []


def test_no_circle_of_imports():
    assert circles(project_modules()) == []


def test_the_rule_catches_an_import_up_the_layers_and_a_circle(tmp_path):
    """The checks on a hand-made tree: a run module importing a study inside a function, a
    study importing the face, and two observer modules importing each other."""
    for rel, text in {
        "hydraulics/__init__.py": "",
        "observer/__init__.py": "",
        "observer/a.py": "from observer.b import x\n",
        "observer/b.py": "def f():\n    from observer import a\n",
        "skidsteer/__init__.py": "",
        "skidsteer/run/__init__.py": "",
        "skidsteer/run/loop.py": "def g():\n    from skidsteer.studies.paper import h\n",
        "skidsteer/studies/__init__.py": "",
        "skidsteer/studies/paper.py": "from skidsteer.run import loop\nimport skidsteer\n",
    }.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    modules = project_modules(tmp_path)
    bad = violations(modules, tmp_path)
    assert len(bad) == 2, bad
    assert "skidsteer/run/loop.py:2 imports skidsteer.studies.paper" in bad[0]
    assert "skidsteer/studies/paper.py:2 imports skidsteer: the face" in bad[1]
    assert sorted(circles(modules)) == [
        ["observer.a", "observer.b"],
        ["skidsteer.run.loop", "skidsteer.studies.paper"],
    ]


@pytest.mark.parametrize("layer", LAYERS[2:])
def test_each_room_exists_with_a_docstring(layer):
    path = ROOT / Path(*layer.split("."))
    init = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    assert ast.get_docstring(ast.parse(init.read_text())), f"{init} says what the room holds"


def long_functions(root: Path = ROOT, limit: int = 120) -> list[str]:
    """Every function of ``skidsteer/`` longer than ``limit`` lines (nested ones too)."""
    out = []
    for path in sorted((root / "skidsteer").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > limit:
                    out.append(f"{path.relative_to(root)}:{node.lineno} {node.name}: {lines}")
    return out


def test_no_function_in_skidsteer_over_120_lines():
    assert long_functions() == []


def test_the_length_rule_catches_a_long_function(tmp_path):
    (tmp_path / "skidsteer").mkdir()
    body = "".join(f"    x{i} = {i}\n" for i in range(120))
    (tmp_path / "skidsteer" / "m.py").write_text(f"def short():\n    pass\n\n\ndef f():\n{body}")
    assert long_functions(tmp_path) == ["skidsteer/m.py:5 f: 121"]
