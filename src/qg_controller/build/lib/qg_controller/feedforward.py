"""Multirate feedforward C_FF of ref. [12] (Fujimoto, Hori, Kawamura 2001: perfect tracking control).

The nominal plant P_n of eq. (1) in state space, state x = [position m, velocity m/s],
input the current i [A]:

    x' = [[0, 1], [0, -D/J]] x + [[0], [R K_T / J]] i

is discretized exactly with a zero-order hold over Ts, giving (A_d, B_d). The plant is of order
n = 2, so the input multiplicity is N = 2: the current changes every Ts while the reference state
is matched every frame T_r = 2 Ts. Over frame i (samples 2i and 2i+1)

    x[i+1] = A_d^2 x[i] + B_f [u_0, u_1]^T,   B_f = [A_d B_d, B_d],

so u_frame = B_f^{-1} (x_d[i+1] - A_d^2 x_d[i]) with x_d[i] = [r, r'] at t = 2 i Ts. B_f is
invertible for a controllable plant, and the inverse involves no inversion of plant zeros, so
the feedforward is a stable inverse although the single-rate ZOH model of P_n has a zero near
z = -1 (its direct inverse would ring at the Nyquist frequency).
On the nominal plant the state equals the reference state at every frame boundary (perfect
tracking); in between, at odd samples, it is close but not exact.

Because the inputs depend only on the reference, ``current_a(k)`` is a pure function of k; the
last frame is cached so the hot path (once per sample) computes one frame every two calls.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np

from qg_common.scenario import NominalModel

from .discretization import zoh_matrices
from .reference import Reference

__all__ = ['MultirateFeedforward', 'zoh_state_space']

INPUT_MULTIPLICITY = 2  # N = order of P_n


def zoh_state_space(nominal_model: NominalModel, sample_period_s: float) -> Tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d): exact ZOH discretization of P_n over Ts, state [position m, velocity m/s]."""
    J = nominal_model.inertia_kgm2
    D = nominal_model.viscosity_nms_per_rad
    gain = nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
    A = np.array([[0.0, 1.0], [0.0, -D / J]])
    B = np.array([[0.0], [gain / J]])
    A_d, B_d = zoh_matrices(A, B, sample_period_s)
    return np.asarray(A_d, dtype=float), np.asarray(B_d, dtype=float)


class MultirateFeedforward:
    """Perfect-tracking feedforward current [A] for a reference (qg_controller.reference: it reads
    position_m and velocity_mps at the frame ends) on the nominal plant."""

    __slots__ = ('sample_period_s', 'frame_period_s', 'reference', 'A_d', 'B_d', 'B_f',
                 '_Binv', '_Ad2', '_frame', '_u0', '_u1')

    def __init__(self, nominal_model: NominalModel, sample_period_s: float,
                 reference: Reference) -> None:
        if not sample_period_s > 0.0:
            raise ValueError(f'sample_period_s must be > 0, got {sample_period_s!r}')
        self.sample_period_s = float(sample_period_s)
        self.frame_period_s = INPUT_MULTIPLICITY * self.sample_period_s
        self.reference = reference
        self.A_d, self.B_d = zoh_state_space(nominal_model, self.sample_period_s)
        self.B_f = np.hstack([self.A_d @ self.B_d, self.B_d])
        Binv = np.linalg.inv(self.B_f)
        Ad2 = self.A_d @ self.A_d
        # Plain floats: the per-frame solve runs in the 1 kHz loop.
        self._Binv = tuple(tuple(float(v) for v in row) for row in Binv)
        self._Ad2 = tuple(tuple(float(v) for v in row) for row in Ad2)
        self._frame = None
        self._u0 = 0.0
        self._u1 = 0.0

    def frame_currents_a(self, frame: int) -> Tuple[float, float]:
        """(u_0, u_1) [A] of frame i, held over [2i Ts, (2i+1) Ts] and [(2i+1) Ts, (2i+2) Ts]."""
        ref = self.reference
        t0 = frame * self.frame_period_s
        t1 = (frame + 1) * self.frame_period_s
        p0 = ref.position_m(t0)
        v0 = ref.velocity_mps(t0)
        (a00, a01), (a10, a11) = self._Ad2
        w0 = ref.position_m(t1) - (a00 * p0 + a01 * v0)
        w1 = ref.velocity_mps(t1) - (a10 * p0 + a11 * v0)
        (m00, m01), (m10, m11) = self._Binv
        return m00 * w0 + m01 * w1, m10 * w0 + m11 * w1

    def current_a(self, k: int) -> float:
        """Feedforward current [A] held over [k Ts, (k+1) Ts]; 0 before k = 0."""
        if k < 0:
            return 0.0
        frame = k >> 1
        if frame != self._frame:
            self._u0, self._u1 = self.frame_currents_a(frame)
            self._frame = frame
        return self._u1 if k & 1 else self._u0
