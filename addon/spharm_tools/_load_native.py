"""Finds the native module for the running Python and makes it `spharm_tools._native`, so
every step module's `from . import _native` works however the package was installed:

1. an in-tree build: `_native.cpython-3XY-....so` beside this file (scripts/build.sh);
2. the `spharm_native` wheel installed by pip or by Blender 4.2+ from the extension's
   manifest (`wheels`), whose module carries its own copies of CHOLMOD, OpenBLAS, libgomp,
   once per x86-64 level (v2/: the portable baseline, v3/: AVX2, v4/: AVX-512): the best
   of v2 and v3 this CPU runs is loaded (its flags from /proc/cpuinfo; v4 only when asked,
   see AUTO_LEVELS), or the one the environment variable SPHARM_ISA names (v2, v3, v4; set,
   the in-tree build is passed over). `native_isa()` says which was loaded;
3. a legacy add-on zip (Blender 3.x): the matching wheel in the package's wheels/ folder,
   unpacked once into the package folder (`_wheels/<tag>/`); pure-Python wheels there
   (meshio and its dependencies) go on sys.path as they are, when not importable already.

Where none fits, ImportError names the Python versions found and the one running.
"""
import importlib
import importlib.machinery
import importlib.util
import os
import re
import sys
import zipfile
from pathlib import Path

WHEEL_PACKAGE = "spharm_native"
ISA_ENV = "SPHARM_ISA"
# The x86-64 psABI levels by the flags /proc/cpuinfo shows (lzcnt is "abm" there); a level
# needs its own and every lower level's. The lowest level a wheel holds is its baseline and
# loads on any CPU the package supports.
ISA_FLAGS = {
    "v2": {"cx16", "lahf_lm", "popcnt", "pni", "sse4_1", "sse4_2", "ssse3"},
    "v3": {"abm", "avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "movbe", "xsave"},
    "v4": {"avx512bw", "avx512cd", "avx512dq", "avx512f", "avx512vl"},
}
# Levels picked without SPHARM_ISA. v4 (AVX-512) is carried but loaded only when asked for:
# measured on an AVX-512 CPU it is no faster than v3 overall (bench/results/arch.md).
AUTO_LEVELS = ("v2", "v3")
_loaded_isa = None


class IsaError(ImportError):
    """SPHARM_ISA names a level that cannot be loaded: never passed over for another module."""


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


def cpu_flags(cpuinfo="/proc/cpuinfo"):
    """The CPU's feature flags as Linux lists them (empty where it cannot be read)."""
    try:
        m = re.search(r"^flags\s*:(.*)$", Path(cpuinfo).read_text(), re.M)
    except OSError:
        return set()
    return set(m.group(1).split()) if m else set()


def missing_flags(level, flags):
    """Flags `level` needs that `flags` lacks (its own and the lower levels')."""
    need = set()
    for name, own in ISA_FLAGS.items():
        need |= own
        if name == level:
            return sorted(need - flags)
    raise ValueError(level)


def choose_level(available, flags, forced=None):
    """The level to import of `available` (the wheel's, lowest first): `forced` if given, else
    the highest of AUTO_LEVELS the CPU with `flags` runs; the lowest is the baseline and
    always allowed."""
    runs = [v for v in available if v == available[0] or not missing_flags(v, flags)]
    if not forced:
        return [v for v in runs if v in AUTO_LEVELS or v == runs[0]][-1]
    if forced not in available:
        raise IsaError(f"{ISA_ENV}={forced}: the native module has the levels {', '.join(available)}; "
                       f"set {ISA_ENV} to one of them, or unset it to pick the best")
    if forced not in runs:
        raise IsaError(f"{ISA_ENV}={forced}: this CPU lacks {', '.join(missing_flags(forced, flags))}; "
                       f"it runs the levels {', '.join(runs)}")
    return forced


def wheel_levels(package_dir):
    """Levels of the installed spharm_native package folder that hold a module for this Python."""
    names = [f"_native{s}" for s in importlib.machinery.EXTENSION_SUFFIXES + importlib.machinery.SOURCE_SUFFIXES]
    return [v for v in ISA_FLAGS if any((Path(package_dir) / v / n).is_file() for n in names)]


def _import_wheel():
    """spharm_native's module at the chosen level (ImportError if the package is absent)."""
    global _loaded_isa
    spec = importlib.util.find_spec(WHEEL_PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"No module named '{WHEEL_PACKAGE}'")
    folder = list(spec.submodule_search_locations)[0]
    available = wheel_levels(folder)
    if not available:
        raise ImportError(f"{folder} holds no native module for Python {_version(python_tag())}")
    level = choose_level(available, cpu_flags(), os.environ.get(ISA_ENV))
    module = importlib.import_module(f"{WHEEL_PACKAGE}.{level}._native")
    _loaded_isa = "x86-64-" + level
    return module


def native_isa():
    """The instruction-set level of the native module loaded: x86-64-v2, -v3 or -v4 (the
    packaged module's), or "in-tree build" (scripts/build.sh, SPHARM_ARCH)."""
    return _loaded_isa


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
    importlib.invalidate_caches()
    return _import_wheel()


def load(package, folder):
    """Register the native module as `<package>._native`; returns it."""
    name = package + "._native"
    if name in sys.modules:
        return sys.modules[name]
    global _loaded_isa
    _pure_wheels_on_path(folder)
    failures = []
    forced = os.environ.get(ISA_ENV)
    if not forced:
        try:
            module = importlib.import_module(name)
            _loaded_isa = "in-tree build"
            return module
        except ImportError as e:
            failures.append(e)
    try:
        module = _import_wheel()
    except IsaError:
        raise
    except ImportError as e:
        failures.append(e)
        module = _from_bundled_wheel(folder)
    if module is None and forced:
        raise IsaError(f"{ISA_ENV}={forced} picks a level of the packaged native module "
                       f"({WHEEL_PACKAGE}), which is not installed; unset {ISA_ENV} for the in-tree build")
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
