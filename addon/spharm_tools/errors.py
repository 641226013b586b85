"""Exceptions of the public API.

Every error a user can cause is a ``SpharmError`` (a ``ValueError``) whose message says what
to change and names the argument, file or row at fault. The class is defined by the native
module, whose single exception translator turns the core's ``std::invalid_argument`` into it,
so a failure inside C++ and a refusal in Python are the same type; so is ``MeshError``, from
the core's ``spharm::MeshError`` (the mesh check of a step that runs it inside C++).
"""
try:
    from ._native import Cancelled, MeshError, SpharmError
except ImportError:  # pragma: no cover - only while the module is not built

    class SpharmError(ValueError):
        """A user-fixable problem with the input of a spharm-tools call."""

    class Cancelled(RuntimeError):
        """A progress callback returned False."""

    class MeshError(SpharmError):
        pass

SpharmError.__doc__ = "A user-fixable problem with the input of a spharm-tools call."
SpharmError.__module__ = __name__


def _mesh_error_init(self, message, defect=None, elements=None):
    SpharmError.__init__(self, message)
    self.defect = defect
    self.elements = elements if elements is not None else []


# The native class, raised from C++ and from Python alike: MeshError(message, defect=...,
# elements=...) here; the translator sets both attributes on what the core threw.
MeshError.__init__ = _mesh_error_init
MeshError.__doc__ = """The mesh cannot be used (not closed, not manifold, several components, genus > 0...).

    ``defect`` names the defect (e.g. ``"open_boundary"``), ``elements`` holds the offending
    vertex or face indices where that helps to find it.
    """
MeshError.__module__ = __name__


class RegistrationFoldError(SpharmError):
    """No certified (fold-free, degree-one) warp was found. ``result`` holds the best
    uncertified Registration for inspection (None when the landmarks were refused before any
    warp), ``pairs`` the landmark index pairs found at fault."""

    def __init__(self, message, result=None, pairs=()):
        super().__init__(message)
        self.result = result
        self.pairs = list(pairs)
