"""A Study for the statistics tests: the StatisticsMixin over arrays (points, table, an
optional sampling mesh and coefficients), its points taken as already in one frame."""
import numpy as np

from spharm_tools.population import analyses


class ArrayStudy(analyses.StatisticsMixin):
    def __init__(self, X, table, F=None, C=None):
        self._X, self._table, self._C = X, table, C
        if F is not None:
            self.sampling = (np.zeros((X.shape[1], 3)), F)

    def points(self):
        return self._X

    def table(self):
        return self._table

    def coefficients(self, registered=True):
        return self._C

    def test_procrustes(self):
        return "none"
