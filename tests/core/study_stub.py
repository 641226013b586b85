"""Stand-ins for Study in the statistics tests: `with_analyses` gives a class that holds an
analyses.Analyses in self.analyses every public method of Analyses, delegated as Study
delegates them (analyses.delegate); ArrayStudy is one over arrays (points, table, an
optional sampling mesh and coefficients), its points taken as already in one frame."""
import numpy as np

from spharm_tools.population import analyses


def with_analyses(cls):
    for name in vars(analyses.Analyses):
        if not name.startswith("_"):
            setattr(cls, name, analyses.delegate(name))
    return cls


@with_analyses
class ArrayStudy:
    def __init__(self, X, table, F=None, C=None):
        self._X, self._table, self._C = X, table, C
        if F is not None:
            self.sampling = (np.zeros((X.shape[1], 3)), F)
        self.analyses = analyses.Analyses(self, procrustes="none")

    def points(self):
        return self._X

    def table(self):
        return self._table

    def coefficients(self, registered=True):
        return self._C
