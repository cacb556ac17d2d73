"""Zero-order-hold and Tustin discretization by scipy.linalg alone (no scipy.signal).

Importing ``scipy.signal`` costs a node about 1 s of start-up (it pulls in scipy.stats); the
controller needs two of its conversions only. These functions do the linear algebra
``scipy.signal.cont2discrete`` does for them, step by step with the same numpy and scipy.linalg
calls, so that the matrices and coefficients are bit-identical to it (tested against it):

* :func:`zoh_matrices`: the matrix exponential of the augmented matrix [[A, B], [0, 0]] Ts,
  whose upper blocks are A_d = e^(A Ts) and B_d = integral_0^Ts e^(A s) ds B.
* :func:`tustin_transfer_function`: s = (2/Ts)(z - 1)/(z + 1) on a SISO transfer function, via
  its controller canonical state space, the bilinear transform of that (alpha = 1/2), and the
  characteristic polynomials of the result (``scipy.signal``'s tf2ss, gbt and ss2tf).
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
from scipy import linalg

__all__ = ['zoh_matrices', 'tustin_transfer_function']


def zoh_matrices(a: np.ndarray, b: np.ndarray, sample_period_s: float) -> Tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of x' = A x + B u with u held over each period Ts [s]."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.atleast_2d(np.asarray(b, dtype=float))
    states, inputs = a.shape[0], b.shape[1]
    augmented = np.vstack((np.hstack((a, b)),
                           np.hstack((np.zeros((inputs, states)), np.zeros((inputs, inputs))))))
    upper = linalg.expm(sample_period_s * augmented)[:states, :]
    return upper[:, :states], upper[:, states:]


def tustin_transfer_function(num: Sequence[float], den: Sequence[float],
                             sample_period_s: float) -> Tuple[np.ndarray, np.ndarray]:
    """(num_z, den_z) of the SISO num(s)/den(s) under s = (2/Ts)(z - 1)/(z + 1), descending powers.

    ``den`` must have a nonzero leading coefficient and at least two coefficients, ``num`` no
    more than ``den`` (a proper transfer function); den_z is monic.
    """
    den_s = np.asarray(den, dtype=float)
    num_s = np.asarray(num, dtype=float)
    if len(den_s) < 2 or den_s[0] == 0.0 or len(num_s) > len(den_s):
        raise ValueError('tustin_transfer_function needs a proper num/den of order >= 1')
    num_s, den_s = num_s / den_s[0], den_s / den_s[0]
    order = len(den_s) - 1
    num_s = np.hstack((np.zeros(order + 1 - len(num_s)), num_s))[np.newaxis, :]
    # Controller canonical form of num/den.
    a = np.r_[-np.array([den_s[1:]]), np.eye(order - 1, order)]
    b = np.eye(order, 1)
    c = num_s[:, 1:] - np.outer(num_s[:, 0], den_s[1:])
    d = np.atleast_2d(num_s[:, 0]).reshape((1, 1))
    # The generalized bilinear transform with alpha = 1/2.
    alpha = 0.5
    ima = np.eye(order) - alpha * sample_period_s * a
    a_d = linalg.solve(ima, np.eye(order) + (1.0 - alpha) * sample_period_s * a)
    b_d = linalg.solve(ima, sample_period_s * b)
    c_d = linalg.solve(ima.transpose(), c.transpose()).transpose()
    d_d = d + alpha * np.dot(c, b_d)
    # Back to a transfer function: den = det(zI - A_d), num = det(zI - A_d + B_d C_d) + (D - 1) den.
    den_z = np.poly(a_d)
    num_z = np.poly(a_d - np.dot(b_d, np.atleast_2d(c_d[0, :]))) + (d_d[0] - 1) * den_z
    return num_z / den_z[0], den_z / den_z[0]
