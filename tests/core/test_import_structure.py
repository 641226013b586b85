"""The package's modules import each other at module level only: a function-level import of
a spharm_tools module is how an import cycle hides, so none may come back. Lazy imports of
optional or Blender-only third-party packages (zarr, matplotlib, bpy, ...) stay allowed."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "addon" / "spharm_tools"

# (module, imported): the add-on's register()/unregister() load blender/, which imports bpy,
# only when Blender registers the add-on (outside Blender the package must import without it).
ALLOWED = {("__init__.py", ".blender")}


def _internal(node):
    """The spharm_tools module an import statement names, or None for a third-party one."""
    if isinstance(node, ast.ImportFrom):
        if node.level:
            return "." * node.level + (node.module or "")
        return node.module if (node.module or "").split(".")[0] == "spharm_tools" else None
    names = [a.name for a in node.names if a.name.split(".")[0] == "spharm_tools"]
    return names[0] if names else None


def function_level_imports(source):
    """(line, module) of every import of a spharm_tools module inside a function body."""
    found = set()
    for fn in ast.walk(ast.parse(source)):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)) and _internal(node):
                    found.add((node.lineno, _internal(node)))
    return sorted(found)


def test_detector_finds_relative_and_absolute_imports_in_functions():
    src = ("import numpy\nfrom . import core\n"
           "def f():\n    import zarr\n    from ..population import store\n"
           "class A:\n    def g(self):\n        import spharm_tools.core as sp\n"
           "        def h():\n            from spharm_tools import proxy\n")
    assert function_level_imports(src) == [(5, "..population"), (8, "spharm_tools.core"),
                                           (10, "spharm_tools")]


def test_no_function_level_import_of_a_package_module():
    paths = sorted(PKG.rglob("*.py"))
    assert len(paths) > 40 and PKG / "core.py" in paths
    bad = [f"{p.relative_to(PKG)}:{line}: {mod}"
           for p in paths for line, mod in function_level_imports(p.read_text())
           if (str(p.relative_to(PKG)), mod) not in ALLOWED]
    assert not bad, ("function-level imports of spharm_tools modules (import at module level; "
                     "a cycle means the dependency should point one way):\n" + "\n".join(bad))
