"""Finds the native module for the running Python and makes it `spharm_tools._native`, so
every step module's `from . import _native` works however the package was installed:

1. an in-tree build: `_native.cpython-3XY-....so` beside this file (scripts/build.sh);
2. the `spharm_native` wheel installed by pip or by Blender 4.2+ from the extension's
   manifest (`wheels`), whose module carries its own copies of CHOLMOD, OpenBLAS, libgomp;
3. a legacy add-on zip (Blender 3.x): the matching wheel in the package's wheels/ folder,
   unpacked once into the package folder (`_wheels/<tag>/`); pure-Python wheels there
   (meshio and its dependencies) go on sys.path as they are, when not importable already.

Where none fits, ImportError names the Python versions found and the one running.
"""
import importlib
import re
import sys
import zipfile
from pathlib import Path

WHEEL_PACKAGE = "spharm_native"


def python_tag():
    return "cp%d%d" % sys.version_info[:2]


def _version(tag):
    return f"{tag[2]}.{tag[3:]}"


def available_pythons(folder):
    """Python tags (cp311, ...) of the native modules and wheels found in `folder`."""
    folder = Path(folder)
    tags = {f"cp{m.group(1)}" for f in folder.glob("_native.cpython-*.so")
            if (m := re.match(r"_native\.cpython-(\d+)", f.name))}
    tags |= {m.group(1) for f in (folder / "wheels").glob(f"{WHEEL_PACKAGE}-*.whl")
             if (m := re.search(r"-(cp\d+)-", f.name))}
    return sorted(tags, key=lambda t: int(t[2:]))


def _pure_wheels_on_path(folder):
    """Pure-Python wheels of wheels/ importable straight from the zip (zipimport)."""
    try:
        import meshio  # noqa: F401  (a Blender with meshio needs none of them)
        return
    except ImportError:
        pass
    for whl in sorted((Path(folder) / "wheels").glob("*-py3-none-any.whl")):
        if str(whl) not in sys.path:
            sys.path.append(str(whl))


def _from_bundled_wheel(folder):
    tag = python_tag()
    wheels = sorted((Path(folder) / "wheels").glob(f"{WHEEL_PACKAGE}-*-{tag}-*.whl"))
    if not wheels:
        return None
    target = Path(folder) / "_wheels" / tag
    if not (target / WHEEL_PACKAGE).is_dir():
        with zipfile.ZipFile(wheels[-1]) as z:
            z.extractall(target)
    if str(target) not in sys.path:
        sys.path.insert(0, str(target))
    return importlib.import_module(f"{WHEEL_PACKAGE}._native")


def load(package, folder):
    """Register the native module as `<package>._native`; returns it."""
    name = package + "._native"
    if name in sys.modules:
        return sys.modules[name]
    _pure_wheels_on_path(folder)
    failures = []
    try:
        return importlib.import_module(name)
    except ImportError as e:
        failures.append(e)
    try:
        module = importlib.import_module(f"{WHEEL_PACKAGE}._native")
    except ImportError as e:
        failures.append(e)
        module = _from_bundled_wheel(folder)
    if module is None:
        found = available_pythons(folder)
        if python_tag() in found:  # there is one for this Python, but it does not load
            raise ImportError(f"spharm-tools' native module for Python {_version(python_tag())} "
                              f"does not load: {failures[0]}") from failures[0]
        have = ", ".join(_version(t) for t in found) or "none (build it: bash scripts/build.sh)"
        raise ImportError(
            f"spharm-tools has no native module for Python {sys.version_info[0]}.{sys.version_info[1]} "
            f"(the Python this Blender runs); it carries modules for Python {have}. Install the "
            "package built for this Blender's Python, or build it with that Python")
    sys.modules[name] = module
    setattr(sys.modules[package], "_native", module)
    return module
