"""The bpy-free population view (population/view.py): mode shapes, the sweep, colour ramps,
statistic fields and the legend image, against numpy formulas and the sRGB standard."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

import spharm_tools.core  # noqa: F401  (first: spharm_tools.population alone hits a circular import)
from spharm_tools.errors import SpharmError
from spharm_tools.population import view


def test_srgb_to_linear_matches_the_standard():
    # IEC 61966-2-1: the linear segment below 0.04045, the 2.4 power above
    assert np.allclose(view.srgb_to_linear([0.0, 0.04, 0.5, 1.0]), [0.0, 0.04 / 12.92, 0.21404114, 1.0])


def test_mode_shape_and_sweep():
    rng = np.random.default_rng(0)
    modes = rng.normal(size=(2, 10, 3))
    pca = SimpleNamespace(mean=rng.normal(size=(10, 3)), modes=modes, variance=np.array([4.0, 0.25]))
    assert np.allclose(view.mode_shape(pca, 1, -3.0), pca.mean - 3 * 0.5 * modes[1])
    with pytest.raises(SpharmError, match="mode 3 does not exist"):
        view.mode_shape(pca, 2, 1.0)
    assert view.sweep_keyframes(1, 97) == [(1, 0.0), (25, 3.0), (73, -3.0), (97, 0.0)]
    with pytest.raises(SpharmError, match="at least 4 frames"):
        view.sweep_keyframes(1, 4)


def test_ramp_interpolates_stops_in_srgb():
    stops = ((0.0, (0.0, 0.0, 1.0)), (0.5, (1.0, 1.0, 1.0)), (1.0, (1.0, 0.0, 0.0)))
    srgb = view.ramp_rgba([0.0, 0.25, 0.5, 1.0], stops, linear=False)
    assert np.allclose(srgb[:, :3], [[0, 0, 1], [0.5, 0.5, 1], [1, 1, 1], [1, 0, 0]])
    assert np.allclose(srgb[:, 3], 1)
    lin = view.ramp_rgba([0.25], stops)
    assert np.allclose(lin[0, :3], view.srgb_to_linear([0.5, 0.5, 1.0]))


def test_significance_ramp_cuts_at_alpha():
    vmax = 3.0
    stops = view.significance_stops(vmax, alpha=0.01)  # -log10 0.01 = 2
    f = view.Field("p", "p", np.array([0.0, 1.99, 2.01, 3.0]), 0.0, vmax, stops, 2.0)
    c = f.rgba(linear=False)
    assert np.allclose(c[:2, :3], view.NOT_SIGNIFICANT)
    assert np.allclose(c[2, :3], view.HOT[0][1], atol=0.02)  # just above: the first hot colour
    assert np.allclose(c[3, :3], view.HOT[-1][1])
    with pytest.raises(SpharmError, match="must exceed"):
        view.significance_stops(1.0, alpha=0.05)


def test_statistic_fields_of_a_group_test():
    p_fwe = np.array([1.0, 0.2, 0.04, 0.001])
    effect = np.array([[0, 0, 0], [3, 4, 0], [0, 0, 1], [1, 2, 2.0]])
    test = SimpleNamespace(statistic=np.array([0.0, 1, 5, 9]), p_fwe=p_fwe, p_fdr=p_fwe * 0.5,
                           effect=effect, test="hotelling")
    f = view.statistic_fields(test)
    assert np.allclose(f["p_fwe"].values, [0, -math.log10(0.2), -math.log10(0.04), 3])
    assert f["p_fwe"].vmax == pytest.approx(-math.log10(0.0005))  # the largest of both p maps
    assert f["p_fwe"].threshold == pytest.approx(-math.log10(0.05))
    assert np.allclose(f["effect"].values, [0, 5, 1, 3]) and f["effect"].vmax == 5
    assert (f["statistic"].vmin, f["statistic"].vmax) == (0, 9)
    # no point significant: the range still shows the threshold at most halfway
    test.p_fwe = test.p_fdr = np.full(4, 0.5)
    assert view.statistic_fields(test)["p_fwe"].vmax == pytest.approx(2 * -math.log10(0.05))
    # a signed t gets a symmetric range on the diverging ramp
    test.test, test.statistic = "normal_t", np.array([-4.0, 1, 2, 3])
    t = view.statistic_fields(test)["statistic"]
    assert (t.vmin, t.vmax) == (-4, 4) and t.stops == view.DIVERGING
    assert np.allclose(t.unit([-4, 0, 4]), [0, 0.5, 1])


def test_legend_shows_the_ramp(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.image as mpimg

    f = view.Field("effect", "|a - b|", np.zeros(3), 0.0, 2.0, view.VIRIDIS)
    path = view.write_legend(f, tmp_path / "legend.png", size=(6, 1.3), dpi=100)
    img = mpimg.imread(str(path))
    assert img.shape[:2] == (130, 600)
    # the bar spans axes x 0.05..0.95, y 0.45..0.75 of the figure: sample along its middle
    row = int(round(130 * (1 - 0.6)))
    for t in (0.1, 0.5, 0.9):
        col = int(round(600 * (0.05 + 0.9 * t)))
        want = view.ramp_rgba([t], view.VIRIDIS, linear=False)[0, :3]
        assert np.allclose(img[row, col, :3], want, atol=0.02), t
