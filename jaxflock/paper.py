"""Every number the paper prints, named by equation, table or figure (Paranjape et al. 2018).

One home for the paper's numbers: the code compares against these and imports them from here;
nothing else in the package holds a copy. Decoding notes: docs/model.md (Table I)
and docs/parameters.md.
"""
from __future__ import annotations

__all__ = ["TABLE_I", "TABLE_I_UNITS", "EQ11_R_MIN_DENSE_M", "EQ12_R_MIN_SPARSE_M", "EQ11_C",
           "APPROACH_BOUNDS_M", "FIG16_R_MIN_M", "HERDING_DISTANCE_M", "HERDING_RATIO_16_17",
           "HERDING_RATIO_17_18", "DPMIN_SMALL_M", "DPMIN_SLOPE_M_PER_BIRD", "DPMIN_N_STAR",
           "DPMIN_LAW", "dpmin_law", "EGRET", "EGRET_STEP", "ZERO_EIGENVALUES"]

#: Table I, as decoded in docs/model.md (the only assignment that reproduces the paper's own
#: 5.34 m for eq. 11 with c = 0.5 and 6.4 m for eq. 12). m, 1/s^2, 1/s, m^3/s^2.
TABLE_I: dict[str, float] = dict(
    R_safe=5.0, R_com=15.0, R_fear=10.0, R_agg=5.0, k_s=0.02, k_a=0.4, k_g=0.2, k_p=10.0
)
TABLE_I_UNITS = dict(R_safe="m", R_com="m", R_fear="m", R_agg="m", k_s="1/s^2", k_a="1/s",
                     k_g="1/s", k_p="m^3/s^2")

#: Eq. (11): least approach distance for a dense flock, m (printed 5.34 with c = 0.5: truncated)
EQ11_R_MIN_DENSE_M = 5.34
#: the c of eq. (11) that gives 5.34 m
EQ11_C = 0.5
#: Eq. (12): least approach distance for a sparse flock, m (printed 6.4: rounded)
EQ12_R_MIN_SPARSE_M = 6.4
APPROACH_BOUNDS_M = dict(r_min_dense=EQ11_R_MIN_DENSE_M, r_min_sparse=EQ12_R_MIN_SPARSE_M)
#: Section VIII, Fig. 16: the conservative approach bound, m (Figs. 17-18 use R_agg = 5 m)
FIG16_R_MIN_M = 8.0

#: Section VIII: herding distances of Figs. 16, 17, 18, m (about 700, 270 and 150 m)
HERDING_DISTANCE_M = {"paper-fig16": 700.0, "paper-fig17": 270.0, "paper-fig18": 150.0}
HERDING_RATIO_16_17 = HERDING_DISTANCE_M["paper-fig16"] / HERDING_DISTANCE_M["paper-fig17"]
HERDING_RATIO_17_18 = HERDING_DISTANCE_M["paper-fig17"] / HERDING_DISTANCE_M["paper-fig18"]

#: Section VIII / Remark 1: D_p,min(n) ~ 150 m for small flocks, ~ 17 n m for large ones,
#: threshold n* = 150 / 17 ~ 9 (read off the paper's own simulations)
DPMIN_SMALL_M = 150.0
DPMIN_SLOPE_M_PER_BIRD = 17.0
DPMIN_N_STAR = DPMIN_SMALL_M / DPMIN_SLOPE_M_PER_BIRD
DPMIN_LAW = dict(c0_m=DPMIN_SMALL_M, slope_m_per_bird=DPMIN_SLOPE_M_PER_BIRD,
                 n_star=DPMIN_N_STAR)


def dpmin_law(n):
    """The paper's reading max(150 m, 17 n), m (scalar or array ``n``)."""
    import numpy as np

    return np.maximum(DPMIN_SMALL_M, DPMIN_SLOPE_M_PER_BIRD * np.asarray(n, dtype=float))


#: Section VII-A, the egret's step response: the paper's identified k_g (1/s), ||F_p|| (m/s^2),
#: k_p (m^3/s^2) and k_p / k_g
EGRET = dict(k_g=1.5, F_p_norm=7.8, k_p=1755.0, k_p_over_k_g=1170.0)
#: Section VII-A's egret case: v_d before the engagement, v_d^par during it (m/s), the
#: engagement time (s), the pursuer's distance (m), the engaged fraction, 50 % of the step in
#: about 1 s (read off Fig. 13)
EGRET_STEP = dict(v_d=(-9.0, 2.5, 0.0), v_par=(-7.5, 7.5, 0.0), t_engage=2.5, distance=15.0,
                  engaged_fraction=1.0, t_50=1.0)

#: Lemma 1: the zero eigenvalues of G at an equilibrium (rigid translation and rotation, 3-D)
ZERO_EIGENVALUES = 6
