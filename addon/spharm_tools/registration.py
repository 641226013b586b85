"""Landmark-guided registration (placeholder until the registration work lands)."""


def align_landmarks(V_ind, lm_ind_xyz, lm_tpl_xyz, scale=True):
    raise NotImplementedError


def stps(P, Q):
    raise NotImplementedError


def register_landmarks(S_ind, F_ind, lm_ind_sphere, lm_tpl_sphere, method="r-hstps", **options):
    raise NotImplementedError


def align_foe(V, S, L):
    raise NotImplementedError
