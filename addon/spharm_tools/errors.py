"""Exceptions of the public API.

Every error a user can cause is a ``ValueError`` subclass whose message says what to change;
the native core raises ``ValueError`` (from C++ ``std::invalid_argument``) for the same cases.
"""


class SpharmError(ValueError):
    """A user-fixable problem with the input of a spharm-tools call."""


class MeshError(SpharmError):
    """The mesh cannot be used (not closed, not manifold, several components, genus > 0...).

    ``defect`` names the defect (e.g. ``"open_boundary"``), ``elements`` holds the offending
    vertex or face indices where that helps to find it.
    """

    def __init__(self, message, defect=None, elements=None):
        super().__init__(message)
        self.defect = defect
        self.elements = elements if elements is not None else []


try:  # the native module defines it (a RuntimeError subclass)
    from ._native import Cancelled
except ImportError:  # pragma: no cover - only while the module is not built

    class Cancelled(RuntimeError):
        """A progress callback returned False."""
