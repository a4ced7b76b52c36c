"""The package layout rules, checked on every module from its source (nothing is imported).

* imports point one way, ``classifiers <- memory <- agent <- replay``: a module imports only
  from its own layer or the layers to its left (module-level and function-level imports alike);
* no import circles between modules, direct or round a longer loop;
* no ``_private`` name of one module used by another (``from m import _x`` or ``m._x``);
* nothing loads pickles: no pickle-family module imported (pickle, cPickle, cloudpickle, dill,
  joblib, shelve, marshal), no ``allow_pickle=True``, no ``read_pickle``.

``/work/shared/tools/check_layout.py`` checks the same rules from outside the project; this test
keeps them from regressing in CI. The last test feeds the checker a small project that breaks
every rule, so that a checker which finds nothing cannot pass for a clean layout.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

LAYERS = ("classifiers", "memory", "agent", "replay")
PICKLE_MODULES = {"pickle", "cPickle", "_pickle", "cloudpickle", "dill", "joblib", "shelve", "marshal"}
ROOT = Path(__file__).resolve().parents[1]


def _modules(root: Path) -> dict[str, Path]:
    mods = {}
    for layer in LAYERS:
        for path in sorted((root / layer).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return mods


@functools.lru_cache(maxsize=None)
def _parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _owner(target: str, mods) -> str | None:
    """The module of ours that ``target`` (a dotted module or module.attribute) lives in."""
    while target and target not in mods:
        target = target.rpartition(".")[0]
    return target or None


def _rank(module: str) -> int:
    return LAYERS.index(module.split(".")[0])


def layout_findings(root: Path) -> list[str]:
    """One line per broken rule in the project at ``root`` (empty: the layout is clean)."""
    mods = _modules(root)
    findings, edges = [], {}
    for name, path in mods.items():
        where = path.relative_to(root)
        tree = _parse(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        aliases = {}  # local name -> our module it is bound to (for m._private)
        out = set()
        for node in ast.walk(tree):
            imported = []  # (dotted target, name taken or None, local alias)
            if isinstance(node, ast.Import):
                for a in node.names:
                    imported.append((a.name, None, a.asname or a.name.split(".")[0]))
                    if a.name.split(".")[0] in PICKLE_MODULES:
                        findings.append(f"{where}:{node.lineno}: imports {a.name} (pickle loading); use numpy arrays + JSON")
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                if base.split(".")[0] in PICKLE_MODULES:
                    findings.append(f"{where}:{node.lineno}: imports from {base} (pickle loading); use numpy arrays + JSON")
                imported.append((base, None, None))
                imported += [(f"{base}.{a.name}", a.name, a.asname or a.name) for a in node.names]
            elif isinstance(node, ast.keyword) and node.arg == "allow_pickle":
                if not (isinstance(node.value, ast.Constant) and node.value.value is False):
                    findings.append(f"{where}:{node.value.lineno}: allow_pickle must be False")
            elif isinstance(node, ast.Attribute) and node.attr == "read_pickle":
                findings.append(f"{where}:{node.lineno}: read_pickle loads a pickle; use numpy arrays + JSON")
            for target, taken, alias in imported:
                owner = _owner(target, mods)
                if owner is None or owner == name:
                    continue
                out.add(owner)
                if owner == target and alias:  # a module bound to a local name
                    aliases[alias] = owner
                if taken and taken.startswith("_") and not taken.startswith("__") and owner != target:
                    findings.append(f"{where}:{node.lineno}: takes private name {taken} from {owner}")
                if _rank(owner) > _rank(name):
                    findings.append(f"{where}:{node.lineno}: {name} imports {owner}, a layer above it")
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                findings.append(f"{where}:{node.lineno}: uses private name {node.attr} of {aliases[node.value.id]}")
        edges[name] = out

    state, circles = {}, set()

    def visit(u, stack):
        state[u] = 1
        stack.append(u)
        for v in sorted(edges.get(u, ())):
            if state.get(v) == 1:
                loop = stack[stack.index(v):]
                if frozenset(loop) not in circles:
                    circles.add(frozenset(loop))
                    findings.append("import circle: " + " -> ".join(loop + [v]))
            elif not state.get(v):
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for u in sorted(edges):
        if not state.get(u):
            visit(u, [])
    return findings


def test_every_module_follows_the_layout_rules():
    assert len(_modules(ROOT)) > 50  # the whole project was read, not an empty folder
    findings = layout_findings(ROOT)
    assert findings == [], "\n".join(findings)


def test_the_checker_finds_every_kind_of_broken_rule(tmp_path):
    files = {
        "classifiers/__init__.py": "",
        "classifiers/a.py": "from classifiers.b import _helper\n",
        "classifiers/b.py": "def f():\n    from classifiers import a\n    return a\n\ndef _helper():\n    pass\n",
        "classifiers/c.py": "import numpy as np\nx = np.load('m.npz', allow_pickle=True)\n",
        "memory/__init__.py": "",
        "memory/m.py": "import classifiers.b as b\nb._helper()\n",
        "agent/__init__.py": "",
        "agent/loop.py": "import pickle\nimport pandas\npandas.read_pickle('x')\n",
        "replay/__init__.py": "",
        "replay/cli.py": "from ..agent import loop\n",
    }
    files["classifiers/d.py"] = "def g():\n    from replay.cli import main\n"  # a function-level import upwards
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    found = "\n".join(layout_findings(tmp_path))
    for expected in (
        "classifiers/a.py:1: takes private name _helper from classifiers.b",
        "import circle: classifiers.a -> classifiers.b -> classifiers.a",
        "classifiers/c.py:2: allow_pickle must be False",
        "memory/m.py:2: uses private name _helper of classifiers.b",
        "agent/loop.py:1: imports pickle",
        "agent/loop.py:3: read_pickle",
        "classifiers/d.py:2: classifiers.d imports replay.cli, a layer above it",
    ):
        assert expected in found, f"{expected!r} not found in:\n{found}"
    assert "replay/cli.py" not in found  # replay may import agent (relative import resolved)


def test_tests_share_helpers_through_conftest_not_through_other_test_modules():
    findings = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                if name.startswith("tests.") and name.rpartition(".")[2].startswith("test_"):
                    findings.append(f"{path.relative_to(ROOT)}:{node.lineno}: imports the test module {name}")
    assert findings == [], "\n".join(findings) + "\nmove the shared helper into a conftest.py"


def _is_jit(decorator) -> bool:
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    return (isinstance(target, ast.Name) and target.id in ("jit", "njit")) or (
        isinstance(target, ast.Attribute) and target.attr in ("jit", "njit"))


def test_compiled_kernels_call_only_kernels_of_their_own_file():
    """numba's cache (one per source file) does not notice an edit to a kernel of another file
    that a cached kernel calls: kernels that call each other live in one module."""
    kernels, imported, trees = {}, {}, {}
    for name, path in _modules(ROOT).items():
        trees[name] = tree = _parse(path)
        kernels[name] = {n.name for n in tree.body if isinstance(n, ast.FunctionDef) and any(map(_is_jit, n.decorator_list))}
        imported[name] = {(a.asname or a.name): (n.module, a.name) for n in ast.walk(tree)
                          if isinstance(n, ast.ImportFrom) and n.module for a in n.names}
    findings = []
    for name, tree in trees.items():
        for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name in kernels[name]):
            for call in (c for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)):
                module, original = imported[name].get(call.func.id, (None, None))
                if module in kernels and original in kernels[module]:
                    findings.append(f"{name}.{fn.name} calls the kernel {module}.{original}")
    assert sum(map(len, kernels.values())) > 20  # the kernels were found
    assert findings == [], "\n".join(findings) + "\nmove kernels that call each other into one module"
