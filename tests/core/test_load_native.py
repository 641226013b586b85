"""How the package finds its native module (spharm_tools/_load_native.py): a bundled wheel of
the running Python is unpacked and used (the legacy add-on zip), pure-Python wheels go on
sys.path, and a package carrying modules for other Pythons only is refused naming them."""
import sys
import types
import zipfile

import pytest

from spharm_tools import _load_native


@pytest.fixture
def fake_package(tmp_path, monkeypatch):
    """An empty package `fakepkg` in tmp_path/fakepkg, its wheels under a private name."""
    folder = tmp_path / "fakepkg"
    (folder / "wheels").mkdir(parents=True)
    monkeypatch.setitem(sys.modules, "fakepkg", types.ModuleType("fakepkg"))
    monkeypatch.setattr(_load_native, "WHEEL_PACKAGE", "fakepkg_native_wheel")
    monkeypatch.setattr(sys, "path", list(sys.path))
    yield folder
    for name in [m for m in sys.modules if m.startswith("fakepkg")]:
        del sys.modules[name]


def test_refused_naming_the_pythons(fake_package):
    (fake_package / "_native.cpython-399-x86_64-linux-gnu.so").write_bytes(b"")
    (fake_package / "wheels" / "fakepkg_native_wheel-0.1.0-cp398-cp398-manylinux_2_35_x86_64.whl").write_bytes(b"")
    running = "%d.%d" % sys.version_info[:2]
    with pytest.raises(ImportError, match=rf"no native module for Python {running} .* for Python 3\.98, 3\.99"):
        _load_native.load("fakepkg", fake_package)
    assert _load_native.available_pythons(fake_package) == ["cp398", "cp399"]


def test_the_wheel_of_this_python_is_unpacked_and_used(fake_package):
    tag = _load_native.python_tag()
    wheel = fake_package / "wheels" / f"fakepkg_native_wheel-0.1.0-{tag}-{tag}-manylinux_2_35_x86_64.whl"
    with zipfile.ZipFile(wheel, "w") as z:  # a stand-in: the loader only imports it
        z.writestr("fakepkg_native_wheel/__init__.py", "")
        z.writestr("fakepkg_native_wheel/v2/_native.py", "ANSWER = 42\n")  # the baseline level
    module = _load_native.load("fakepkg", fake_package)
    assert module.ANSWER == 42
    assert sys.modules["fakepkg._native"] is module and sys.modules["fakepkg"]._native is module
    assert (fake_package / "_wheels" / tag / "fakepkg_native_wheel" / "v2" / "_native.py").is_file()
