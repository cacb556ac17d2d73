"""A planted tuning problem shared by the tuner tests: e_c built by eq. (4) from a known step."""

import numpy as np

from qg_tuner.tuning import predict_error

K_Q, K_S0, K_Z = 10, 14, 40      # glitch bottom starts, planted tau_s, back to 0 [samples]
GLITCH_M = 700e-9
G_S0 = 0.15                      # planted g_s [A]


def planted_e_p(n: int) -> np.ndarray:
    """An e_p meeting (5) with margin (mirrored frame): a negative glitch whose bottom is flat
    from K_Q to K_S0 (so no earlier timing can keep (11)), back to exactly 0 at K_Z."""
    k = np.arange(n, dtype=float)
    shape = np.zeros(n)
    rise = k <= K_Q
    shape[rise] = np.sin(0.5 * np.pi * k[rise] / K_Q) ** 2
    shape[(k > K_Q) & (k <= K_S0)] = 1.0
    fall = (k > K_S0) & (k < K_Z)
    shape[fall] = np.cos(0.5 * np.pi * (k[fall] - K_S0) / (K_Z - K_S0)) ** 2
    return -GLITCH_M * shape


def planted_e_c(e_us_model: np.ndarray) -> np.ndarray:
    """e_c = e_p - g_s0 e_us(tau - tau_s0): the conventional error whose tuned step is
    (K_S0 Ts, G_S0) exactly (eq. 4 undone)."""
    return predict_error(planted_e_p(e_us_model.size), e_us_model, K_S0, -G_S0)
