"""The house's import rules, checked on the source: who may import whom, and no import circles.

- groundstation, vehicle_agent and emulator use swarmlink and never each other, except the CLI
  (groundstation.cli, groundstation.commands, groundstation.__main__) and the embedded launcher
  (a module whose name contains "embedded"), which start all three;
- swarmlink imports none of the three; nothing but the CLI imports groundstation.commands;
- no module imports itself back through others (a circle), counting imports inside functions too,
  since a function-level import that closes a circle is the same tangle, only hidden;
- imports under `if TYPE_CHECKING:` do not count (annotations only);
- no product module is over 400 lines.
A `from package import name` counts as an import of the submodule that defines `name`.
"""
from __future__ import annotations

import ast
import functools
import importlib
import inspect
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIDES = ("groundstation", "vehicle_agent", "emulator")
PACKAGES = ("swarmlink",) + SIDES


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = p.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = p
    return out


MODULES = _modules()


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
            for m in n.body:
                lines.update(range(m.lineno, (m.end_lineno or m.lineno) + 1))
    return lines


def _defining_module(package: str, name: str) -> str:
    """The submodule of `package` where `name` comes from (the package itself when unknown)."""
    if f"{package}.{name}" in MODULES:
        return f"{package}.{name}"
    try:
        obj = getattr(importlib.import_module(package), name)
    except (ImportError, AttributeError):
        return package
    mod = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isfunction(obj)) else None
    if mod in MODULES:
        return mod
    for m, mod_obj in list(sys.modules.items()):
        if m.startswith(package + ".") and m in MODULES and getattr(mod_obj, name, None) is obj:
            return m
    return package


@functools.cache
def imports() -> dict[str, set[str]]:
    """module -> the project modules it imports (anywhere in the file, TYPE_CHECKING blocks aside).
    Read once per test process: three rules check the same graph (nothing here changes it)."""
    graph: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_lines(tree)
        deps: set[str] = set()
        is_pkg = path.name == "__init__.py"
        for n in ast.walk(tree):
            if getattr(n, "lineno", 0) in skip:
                continue
            if isinstance(n, ast.Import):
                deps.update(a.name for a in n.names if a.name.split(".")[0] in PACKAGES)
            elif isinstance(n, ast.ImportFrom):
                if n.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[:len(base) - (n.level - 1)]
                    target = ".".join(base + ([n.module] if n.module else []))
                else:
                    target = n.module or ""
                if target.split(".")[0] not in PACKAGES:
                    continue
                for a in n.names:
                    deps.add(_defining_module(target, a.name) if target in MODULES and
                             (MODULES[target].name == "__init__.py") else target)
        deps.discard(mod)
        graph[mod] = {d for d in deps if d in MODULES}
    return graph


def _is_cli(mod: str) -> bool:
    return mod in ("groundstation.cli", "groundstation.__main__") or mod.startswith("groundstation.commands")


def _may_cross(mod: str) -> bool:
    return _is_cli(mod) or "embedded" in mod.split(".")[-1]


def test_sides_use_only_swarmlink():
    bad = []
    for mod, deps in imports().items():
        side = mod.split(".")[0]
        for d in deps:
            other = d.split(".")[0]
            if side == "swarmlink" and other != "swarmlink":
                bad.append(f"{mod} -> {d} (swarmlink imports none of the three sides)")
            elif side in SIDES and other in SIDES and other != side and not _may_cross(mod):
                bad.append(f"{mod} -> {d} (only the CLI and *embedded* modules may cross sides)")
    assert not bad, "forbidden imports:\n" + "\n".join(sorted(bad))


def test_nothing_but_the_cli_imports_commands():
    bad = [f"{m} -> {d}" for m, deps in imports().items() for d in deps
           if d.startswith("groundstation.commands") and not _is_cli(m)]
    assert not bad, "library code imports groundstation.commands:\n" + "\n".join(sorted(bad))


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component with more than one module (Tarjan)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]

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
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    cycles = _cycles(imports())
    assert not cycles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_checker_sees_a_forbidden_import_and_a_circle():
    """The rules above would catch what they claim to (checked on a made-up graph)."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert not _may_cross("groundstation.fleet.runtime") and _may_cross("groundstation.fleet.embedded")
    assert _is_cli("groundstation.commands.run") and not _is_cli("groundstation.replay")


def test_no_product_module_over_400_lines():
    """One room per concern: a module past 400 lines is doing two things (the house's rule)."""
    long = {name: n for name, p in MODULES.items() if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long
