"""The enumerations and method defaults the Python layer and the add-on read from the native
module: each list is exactly what the core's parser takes, and each default is what the core
does when the option is left out."""
import numpy as np
import pytest

import spharm_tools.core as sp
from spharm_tools import _native, _validate, expansion, parameterization, registration
from spharm_tools.population import pipeline

ENUMS = [  # (exported names, option struct, its field)
    (expansion.METHODS, _native.ExpandOptions, "method"),
    (parameterization.METHODS, _native.ParameterizeOptions, "method"),
    (parameterization.LENGTH_TERMS, _native.ParameterizeOptions, "length_term"),
    (registration.METHODS, _native.RegisterOptions, "method"),
    (registration.SCHEMES, _native.RegisterOptions, "scheme"),
]


@pytest.mark.parametrize("names, struct, field", ENUMS)
def test_each_exported_name_is_one_the_core_parses(names, struct, field):
    assert isinstance(names, tuple) and len(set(names)) == len(names) >= 2
    o = struct()
    assert getattr(o, field) in names          # the default is one of them
    for n in names:
        setattr(o, field, n)
        assert getattr(o, field) == n          # parsed and named back the same
    with pytest.raises(sp.SpharmError):
        setattr(o, field, "no-such-" + field)


def test_the_lists_the_issue_names():
    """The expansion list includes the fast pass, which the add-on's solver menu lacked."""
    assert "fast" in expansion.METHODS and "auto" in expansion.METHODS
    assert set(registration.METHODS) == {"bstps", "hstps", "r-bstps", "r-hstps"}


def test_method_defaults_are_the_cores():
    assert registration.DEFAULT_METHOD == _native.RegisterOptions().method == "r-hstps"
    assert expansion.DEFAULT_METHOD == _native.ExpandOptions().method == "auto"
    assert pipeline.DEFAULTS["landmark_method"] == registration.DEFAULT_METHOD
    assert pipeline.DEFAULTS["expand_method"] == expansion.DEFAULT_METHOD


@pytest.mark.parametrize("method", parameterization.METHODS)
def test_method_length_weight_is_what_parameterize_uses(method):
    """A map made with the method's default length weight (length_weight < 0) is the map
    made with method_length_weight(method) given explicitly: the exported weight is the one
    parameterize applies."""
    V, F = sp.icosphere(2)
    V = V * np.array([1.0, 0.6, 0.35])  # an ellipsoid: the length term matters
    w = _native.method_length_weight(method)
    assert w > 0
    implicit = sp.parameterize(V, F, method)
    explicit = sp.parameterize(V, F, method, length_weight=w)
    other = sp.parameterize(V, F, method, length_weight=w + 0.5)
    assert np.array_equal(implicit, explicit)
    assert not np.allclose(implicit, other)
    assert method in parameterize_doc_weights()


def parameterize_doc_weights():
    """The methods whose weight the parameterize docstring states as the core's."""
    doc = sp.parameterize.__doc__
    return [m for m in parameterization.METHODS
            if f"(length_weight {_native.method_length_weight(m):g})" in doc and f"<{m}>" not in doc]


def test_option_defaults_helper_reads_the_struct():
    d = _validate.option_defaults(_native.RegisterOptions)
    assert d["method"] == registration.DEFAULT_METHOD and "top_k" in d
