"""Tuning of the injected step (tau_s, g_s) from a recorded error e_c (Section IV, Fig. 8).

Notation of the paper, tau [s] from the reversal of the reference, errors [m], currents [A]:

    e_p(tau) = e_c(tau) + g_s e_us(tau - tau_s)                          (4)  superposition
    -e_q <= e_p(tau) <= 0  for all tau                                   (5)  objective
    g_s = max_{tau >= tau_i} e_c(tau) / (-e_us(tau - tau_s))             (10) size for a timing
    min e_p >= -e_q                                                      (11) glitch not larger
    tau_q <= tau_s <= tau_i                                              (12) timing window

with e_us of eq. (9) or of the sampled loop (``step_response``). The procedure of Fig. 8 steps
tau_s from tau_q by Ts, takes g_s by (10) and accepts the first tau_s meeting (11). When none
does, Section V-B relaxes (5); here by one of RELAXATIONS, always named in the result.

Signs (the README's conventions): e = r - x. A reversal has the direction d = +1 / -1 of the reference
velocity after it. The paper's reversal is d = -1: the glitch is negative, e_q = -min e_c > 0
at tau_q, tau_i is the first sample after tau_q with e_c >= 0 and the inverse response is the
positive lobe after it; a positive current step gives e_us <= 0, so g_s > 0. Every function
here that says "mirrored" works in e_m = -d e_c, which equals e_c at d = -1 and flips the signs
at d = +1, so the paper's formulas hold unchanged for both directions. The g_s reported is the
paper's positive size in that frame; the controller applies -d g_s from tau_s on
(qg_controller.step_injection), which is the right sign for both.

Eq. (10) is evaluated as the paper writes it, g_s = max e_c / (-e_us), with no offset on e_c,
over one of EQ10_FORMS:

* 'lobe' (default): over the inverse lobe of e_c, from tau_i to where the lobe returns below
  the noise floor (the first sample after the lobe's peak with e_m < floor; with floor 0, where
  e_c crosses zero again). After the lobe, e_c and e_us are both a few counts or less, and the
  ratio of two such numbers says nothing about the inverse response;
* 'window': the literal max over every tau >= tau_i of the window (up to the next reversal).

Inside the range, samples below the noise floor noise_floor_m [m] are ignored (not shifted):
an error below the floor is no inverse response. With rounding_m > 0 [m] (half an encoder
count, for a trace whose positions lie on the encoder's grid) each term of (10) is taken at
the lower edge e_m - rounding_m of the sample's rounding interval: the smallest g_s that the
recorded samples cannot tell from a full suppression. Without it, the max of (10) picks the
sample whose rounding happened to go up most, which on a 1 nm encoder moves g_s by 20-40 %
(the tail of the lobe is a few counts where e_us is small).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign
from qg_controller.step_injection import StepInjection

from .checks import check_numbers
from .errors import TuningError
from .step_response import STEP_MODELS, StepResponseError, unit_step_error

__all__ = ['TuningError', 'RELAXATIONS', 'EQ10_FORMS', 'ReversalFeatures', 'reversal_features',
           'lobe_end_index', 'feature_indices', 'predict_error', 'TuningResult', 'tune_direction',
           'tune_mirrored', 'TraceWindows', 'split_reversals', 'tune_trace']

RELAXATIONS = ('cutoff', 'inverse', 'glitch', 'none')
EQ10_FORMS = ('lobe', 'window')

# e_us(tau - tau_s) counts as zero (sample skipped in (10)) below this fraction of its peak.
_E_US_ZERO_FRACTION = 1e-9
# Float slack on (11) and on "no inverse response left", as a fraction of e_q.
_ROUNDING_FRACTION = 1e-9
# A sample of tau is on the Ts grid within this fraction of Ts.
_GRID_FRACTION = 1e-3


@dataclass(frozen=True)
class ReversalFeatures:
    """Features of e_c after one reversal, mirrored frame: tau_q_s [s] the glitch timing,
    e_q_m [m] > 0 its size, tau_i_s [s] the zero-cross (first sample after tau_q with e >= 0)."""

    tau_q_s: float
    e_q_m: float
    tau_i_s: float


def feature_indices(e_m: np.ndarray) -> Tuple[int, float, int]:
    """(k_q, e_q, k_i) of a mirrored error; raises TuningError when there is no glitch or no
    zero-cross after it."""
    if e_m.size == 0:
        raise TuningError('empty error window')
    k_q = int(np.argmin(e_m))
    e_q = -float(e_m[k_q])
    if not e_q > 0.0:
        raise TuningError('no quadrant glitch: the mirrored error never goes below 0')
    after = np.flatnonzero(e_m[k_q + 1:] >= 0.0)
    if after.size == 0:
        raise TuningError(f'no zero-cross after the glitch at sample {k_q} '
                          f'(window of {e_m.size} samples too short?)')
    return k_q, e_q, k_q + 1 + int(after[0])


def reversal_features(tau_s_array: np.ndarray, e_mirrored: np.ndarray) -> ReversalFeatures:
    """tau_q, e_q and tau_i of one reversal window: tau [s] and the mirrored error e_m [m]."""
    tau = np.asarray(tau_s_array, dtype=float)
    e_m = np.asarray(e_mirrored, dtype=float)
    if tau.shape != e_m.shape or tau.ndim != 1:
        raise TuningError(f'tau and error must be 1-D of one length, got {tau.shape} and '
                          f'{e_m.shape}')
    k_q, e_q, k_i = feature_indices(e_m)
    return ReversalFeatures(float(tau[k_q]), e_q, float(tau[k_i]))


def lobe_end_index(e_mirrored: np.ndarray, k_i: int, noise_floor_m: float = 0.0) -> Optional[int]:
    """The end (exclusive) of the inverse lobe that starts at k_i: the first sample after the
    lobe's peak with e_m < noise_floor_m (e_m < 0 with floor 0), or None when the window
    ends before the lobe returns below the floor."""
    e_m = np.asarray(e_mirrored, dtype=float)
    if k_i >= e_m.size:
        return None
    peak = k_i + int(np.argmax(e_m[k_i:]))
    below = np.flatnonzero(e_m[peak:] < noise_floor_m) if noise_floor_m > 0.0 else \
        np.flatnonzero(e_m[peak:] < 0.0)
    return peak + int(below[0]) if below.size else None


def predict_error(e_c: np.ndarray, e_us: np.ndarray, shift_samples: int, g_s: float) -> np.ndarray:
    """Eq. (4) on the sample grid: e_p[k] = e_c[k] + g_s e_us[k - shift] (0 for k < shift).

    e_c [m] and the result are in the paper's (mirrored) frame; e_us [m/A] starts at tau = 0
    and has at least len(e_c) samples; g_s [A]. For the original sign at direction d, pass
    -d * e and multiply the result by -d.
    """
    e_c = np.asarray(e_c, dtype=float)
    e_us = np.asarray(e_us, dtype=float)
    n = e_c.size
    shift = int(shift_samples)
    if shift < 0:
        raise TuningError(f'shift_samples must be >= 0, got {shift_samples!r}')
    if e_us.size < n:
        raise TuningError(f'e_us has {e_us.size} samples, the error window {n}')
    e_p = e_c.copy()
    if shift < n:
        e_p[shift:] += g_s * e_us[:n - shift]
    return e_p


@dataclass(frozen=True, eq=False)
class TuningResult:
    """The tuned step for one reversal direction and what it is predicted to do.

    direction: +1 / -1 (velocity sign after the reversal). tau_q_s, tau_i_s, tau_s [s] after
    the reversal; e_q_m [m] > 0 the conventional glitch; g_s_a [A] the paper's size (the
    controller applies -direction * g_s_a). relaxed / relaxation: whether and how (5) was
    relaxed ('none', 'cutoff 0.040 s', ...); method: model and procedure used.
    e_p_min_m, e_p_max_m [m]: in the mirrored frame, where (5) reads -e_q <= e_p <= 0, the
    minimum of the predicted error over the window and its maximum over tau >= tau_i (the
    inverse response left). tau_grid_s, e_c_m, e_p_m: the window, with e_c and the prediction
    e_p in the ORIGINAL sign (e = r - x). n_reversals: windows averaged into e_c. eq10: the
    form of (10) used; lobe_end_s [s]: end of the inverse lobe (NaN: window form);
    noise_floor_m, rounding_m [m]: as in the module docstring; e_us_m_per_a: e_us on the grid.
    """

    direction: int
    tau_q_s: float
    e_q_m: float
    tau_i_s: float
    tau_s: float
    g_s_a: float
    relaxed: bool
    relaxation: str
    method: str
    e_p_min_m: float
    e_p_max_m: float
    tau_grid_s: np.ndarray
    e_c_m: np.ndarray
    e_p_m: np.ndarray
    n_reversals: int
    eq10: str = 'lobe'
    lobe_end_s: float = float('nan')
    noise_floor_m: float = 0.0
    rounding_m: float = 0.0
    step_model: str = 'continuous'
    e_us_m_per_a: Optional[np.ndarray] = None

    @property
    def e_p_mirrored_m(self) -> np.ndarray:
        """e_p in the paper's frame (glitch negative, inverse response positive)."""
        return -self.direction * self.e_p_m

    @property
    def e_c_mirrored_m(self) -> np.ndarray:
        """e_c in the paper's frame (glitch negative, inverse response positive)."""
        return -self.direction * self.e_c_m

    @property
    def step_error_m(self) -> np.ndarray:
        """g_s e_us(tau - tau_s) in the paper's frame [m] (eq. 4's second term)."""
        if self.e_us_m_per_a is None:
            return np.full(self.e_c_m.shape, np.nan)
        shift = int(round(self.tau_s / (self.tau_grid_s[1] - self.tau_grid_s[0]))) \
            if self.tau_grid_s.size > 1 else 0
        return predict_error(np.zeros(self.e_c_m.size), self.e_us_m_per_a, shift, self.g_s_a)

    def step_injection(self) -> StepInjection:
        """(tau_s, g_s) as the controller's StepInjection."""
        return StepInjection(self.tau_s, self.g_s_a)

    def describe(self) -> str:
        """One line for the log."""
        inverse = max(self.e_p_max_m, 0.0)
        return (f'd={self.direction:+d}: tau_s={self.tau_s * 1e3:.4g} ms, g_s={self.g_s_a:.6g} A '
                f'(glitch {self.e_q_m * 1e9:.1f} nm at {self.tau_q_s * 1e3:.4g} ms, zero-cross '
                f'{self.tau_i_s * 1e3:.4g} ms; predicted glitch {-self.e_p_min_m * 1e9:.1f} nm, '
                f'inverse {inverse * 1e9:.2f} nm; relaxation {self.relaxation}; '
                f'{self.n_reversals} reversal(s))')


# -- the procedure -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Candidates:
    """Every timing k_s = k_q..k_i of (12) at once (rows), over the window samples (columns)."""

    shifts: np.ndarray      # (m,) k_s
    shifted: np.ndarray     # (m, n) e_us(tau - tau_s) [m/A]
    ratio: np.ndarray       # (m, n) terms of (10) [A]; -inf where skipped
    valid: np.ndarray       # (m, n) samples used by (10)
    g10: np.ndarray         # (m,) eq. (10), clipped at 0; NaN when no sample is usable


def _candidates(e_m: np.ndarray, e_us: np.ndarray, k_q: int, k_i: int, stop: int,
                noise_floor_m: float, rounding_m: float) -> _Candidates:
    """Terms of (10) over k_i <= k < stop, samples below the floor ignored, each at the lower
    edge e_m - rounding_m of its rounding interval."""
    n = e_m.size
    shifts = np.arange(k_q, k_i + 1)
    lag = np.arange(n)[None, :] - shifts[:, None]
    shifted = np.where(lag >= 0, e_us[np.clip(lag, 0, None)], 0.0)
    peak = float(np.max(np.abs(e_us[:n]))) if n else 0.0
    index = np.arange(n)[None, :]
    in_range = (index >= k_i) & (index < stop)
    if noise_floor_m > 0.0:
        in_range = in_range & (e_m >= noise_floor_m)[None, :]
    valid = (-shifted > _E_US_ZERO_FRACTION * peak) & in_range
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(valid, (e_m - rounding_m)[None, :] / np.where(valid, -shifted, 1.0),
                         -np.inf)
    raw = ratio.max(axis=1)
    # No inverse response above the floor: nothing to cancel, g_s = 0.
    g10 = np.where(np.isfinite(raw), np.maximum(raw, 0.0), np.nan)
    return _Candidates(shifts, shifted, ratio, valid, g10)


def _g_bounds(e_m: np.ndarray, shifted: np.ndarray,
              bound_m: float) -> Tuple[np.ndarray, np.ndarray]:
    """Per timing, the interval [lo, hi] of g with min_k (e_m + g e_us(. - tau_s)) >= -bound.

    Exact: each sample is one linear inequality in g. Contains 0 since e_m >= -e_q >= -bound.
    """
    slack = (e_m + bound_m)[None, :]
    with np.errstate(divide='ignore', invalid='ignore'):
        hi = np.where(shifted < 0.0, slack / np.where(shifted < 0.0, -shifted, 1.0), np.inf)
        lo = np.where(shifted > 0.0, -slack / np.where(shifted > 0.0, shifted, 1.0), -np.inf)
    return lo.max(axis=1), hi.min(axis=1)


def _inverse_left(e_m: np.ndarray, c: _Candidates, g: np.ndarray,
                  rounding_m: float) -> np.ndarray:
    """Per timing, the largest e_p (lower edge) over the samples (10) uses, at the sizes g."""
    e_p = e_m[None, :] - rounding_m + g[:, None] * c.shifted
    return np.where(c.valid, e_p, -np.inf).max(axis=1)


def _solve(e_m: np.ndarray, e_us: np.ndarray, k_q: int, e_q: float, k_i: int, stop: int,
           relaxation: str, glitch_tolerance: float, noise_floor_m: float, rounding_m: float,
           sample_period_s: float) -> Tuple[int, float, bool, str]:
    """(k_s, g_s, relaxed, relaxation label) for a mirrored window."""
    c = _candidates(e_m, e_us, k_q, k_i, stop, noise_floor_m, rounding_m)
    if not np.any(np.isfinite(c.g10)):
        # No sample of the lobe above the floor: no inverse response to cancel.
        return k_q, 0.0, False, 'none (no inverse response above the noise floor)'
    tol = _ROUNDING_FRACTION * e_q
    lo, hi = _g_bounds(e_m, c.shifted, e_q + tol)
    usable = np.isfinite(c.g10)

    # Fig. 8: the first tau_s from tau_q whose g_s of (10) meets (11).
    strict = usable & (c.g10 >= lo) & (c.g10 <= hi)
    if strict.any():
        j = int(np.flatnonzero(strict)[0])
        return int(c.shifts[j]), float(c.g10[j]), False, 'none'

    if relaxation == 'none':
        window = f'[{k_q * sample_period_s:.4g}, {k_i * sample_period_s:.4g}] s'
        raise TuningError(f'no tau_s in {window} meets (11) with g_s of (10); '
                          'choose a relaxation')

    if relaxation == 'cutoff':
        # (10) over tau <= cut only; (11) still over the whole window. Running max = every cut.
        running = np.maximum.accumulate(c.ratio, axis=1)
        g_cut = np.maximum(running, 0.0)
        ok = np.isfinite(running) & (g_cut >= lo[:, None]) & (g_cut <= hi[:, None])
        cuts = np.flatnonzero(ok.any(axis=0))
        if cuts.size == 0:
            raise TuningError('no cut-off of e_c gives a solution of (10)-(12)')
        cut = int(cuts[-1])
        j = int(np.flatnonzero(ok[:, cut])[0])
        return (int(c.shifts[j]), float(g_cut[j, cut]), True,
                f'cutoff {cut * sample_period_s:.4g} s')

    # 'inverse' / 'glitch': minimise the inverse response left subject to the glitch bound.
    # Over the samples (10) uses, e_p falls as g grows (e_us < 0 there), so for each timing the
    # least inverse response is reached at min(g10, hi); then take the smallest g reaching that
    # level (it is (10) with the floor raised to it), since a larger g only deepens the error.
    bound = e_q if relaxation == 'inverse' else (1.0 + glitch_tolerance) * e_q
    _, hi_b = _g_bounds(e_m, c.shifted, bound + tol)   # lo <= 0 <= g: only hi can bind
    g_cap = np.where(usable, np.minimum(np.nan_to_num(c.g10), hi_b), 0.0)
    level = np.where(usable, np.maximum(_inverse_left(e_m, c, g_cap, rounding_m), 0.0), np.inf)
    with np.errstate(divide='ignore', invalid='ignore'):
        needed = np.where(c.valid, (e_m[None, :] - rounding_m - level[:, None] - tol)
                          / np.where(c.valid, -c.shifted, 1.0), -np.inf)
    g = np.clip(needed.max(axis=1), 0.0, g_cap)
    j = int(np.flatnonzero(level <= level.min() + tol)[0])
    k_s, g_s = int(c.shifts[j]), float(g[j])
    e_p = predict_error(e_m, e_us, k_s, g_s)
    inverse_nm = max(float(e_p[k_i:stop].max()), 0.0) * 1e9
    if relaxation == 'inverse':
        return k_s, g_s, True, f'inverse {inverse_nm:.3g} nm'
    growth = (-float(e_p.min()) / e_q - 1.0) * 100.0
    label = f'glitch {growth:+.2f} % (tolerance {glitch_tolerance * 100.0:g} %)'
    if level[j] > tol:
        label += f', inverse {inverse_nm:.3g} nm'
    return k_s, g_s, True, label


def _check_options(step_model: str, relaxation: str, glitch_tolerance: float,
                   noise_floor_m: float, eq10: str = 'lobe', rounding_m: float = 0.0) -> None:
    if step_model not in STEP_MODELS:
        raise TuningError(f'step_model must be one of {", ".join(STEP_MODELS)}, got {step_model!r}')
    if relaxation not in RELAXATIONS:
        raise TuningError(f'relaxation must be one of {", ".join(RELAXATIONS)}, got {relaxation!r}')
    if eq10 not in EQ10_FORMS:
        raise TuningError(f'eq10 must be one of {", ".join(EQ10_FORMS)}, got {eq10!r}')
    check_numbers(dict(glitch_tolerance=glitch_tolerance, noise_floor_m=noise_floor_m,
                       rounding_m=rounding_m))


def _unit_step(design: PidDesign, nominal_model: NominalModel, sample_period_s: float,
               n: int, step_model: str) -> np.ndarray:
    try:
        return unit_step_error(design, nominal_model, sample_period_s, n, step_model)
    except StepResponseError as exc:
        raise TuningError(str(exc)) from None


def _method(step_model: str, eq10: str, noise_floor_m: float, rounding_m: float) -> str:
    model = 'eq. (9)' if step_model == 'continuous' else 'ZOH plant + Tustin PID'
    form = 'over the inverse lobe' if eq10 == 'lobe' else 'over the whole window'
    extra = ''
    if noise_floor_m > 0.0:
        extra += f', samples below {noise_floor_m * 1e9:g} nm ignored'
    if rounding_m > 0.0:
        extra += f', rounding +-{rounding_m * 1e9:g} nm'
    return f'Fig. 8, eqs. (10)-(12), (10) {form}; e_us {step_model} ({model}){extra}'


def tune_mirrored(e_m: np.ndarray, e_us: np.ndarray, direction: int, sample_period_s: float, *,
                  step_model: str = 'continuous', relaxation: str = 'cutoff',
                  glitch_tolerance: float = 0.05, noise_floor_m: float = 0.0,
                  rounding_m: float = 0.0, eq10: str = 'lobe',
                  n_reversals: int = 1) -> TuningResult:
    """Fig. 8 on one mirrored window e_m = -direction e_c [m] (tau = k Ts from the reversal),
    with e_us [m/A] on the same grid (at least as long). The result's arrays are in the
    original sign of ``direction``. Raises TuningError (no glitch, no zero-cross, no solution).
    The lobe's end is reported as NaN when it runs to the window's end."""
    e_m = np.asarray(e_m, dtype=float)
    n = e_m.size
    k_q, e_q, k_i = feature_indices(e_m)
    lobe_end = lobe_end_index(e_m, k_i, noise_floor_m)
    # A lobe that never returns below the floor (a noiseless tail) runs to the window's end.
    stop = lobe_end if (eq10 == 'lobe' and lobe_end is not None) else n
    k_s, g_s, relaxed, label = _solve(e_m, e_us, k_q, e_q, k_i, stop, relaxation,
                                      glitch_tolerance, noise_floor_m, rounding_m,
                                      sample_period_s)
    e_p_m = predict_error(e_m, e_us, k_s, g_s)
    tau = np.arange(n) * sample_period_s
    arrays = [tau, (-direction * e_m).copy(), -direction * e_p_m, np.array(e_us[:n], dtype=float)]
    for array in arrays:
        array.setflags(write=False)
    return TuningResult(
        direction=direction, tau_q_s=float(tau[k_q]), e_q_m=e_q, tau_i_s=float(tau[k_i]),
        tau_s=k_s * sample_period_s, g_s_a=g_s, relaxed=relaxed, relaxation=label,
        method=_method(step_model, eq10, noise_floor_m, rounding_m),
        e_p_min_m=float(e_p_m.min()),
        e_p_max_m=float(e_p_m[k_i:stop].max()) if stop > k_i else float(e_p_m[k_i:].max()),
        tau_grid_s=arrays[0], e_c_m=arrays[1], e_p_m=arrays[2], n_reversals=n_reversals,
        eq10=eq10, lobe_end_s=float('nan') if lobe_end is None else lobe_end * sample_period_s,
        noise_floor_m=noise_floor_m, rounding_m=rounding_m, step_model=step_model,
        e_us_m_per_a=arrays[3])


def _tune_window(e_c: np.ndarray, direction: int, e_us: np.ndarray, sample_period_s: float,
                 step_model: str, relaxation: str,
                 glitch_tolerance: float, noise_floor_m: float, n_reversals: int,
                 eq10: str = 'lobe', rounding_m: float = 0.0) -> TuningResult:
    return tune_mirrored(-direction * np.asarray(e_c, dtype=float), e_us, direction,
                         sample_period_s, step_model=step_model, relaxation=relaxation,
                         glitch_tolerance=glitch_tolerance, noise_floor_m=noise_floor_m,
                         rounding_m=rounding_m, eq10=eq10, n_reversals=n_reversals)


def _check_direction(direction: int) -> int:
    if isinstance(direction, bool) or direction not in (1, -1):
        raise TuningError(f'direction must be +1 or -1, got {direction!r}')
    return int(direction)


def tune_direction(tau: np.ndarray, e_c: np.ndarray, direction: int, design: PidDesign,
                   nominal_model: NominalModel, sample_period_s: float,
                   step_model: str = 'continuous', relaxation: str = 'cutoff', *,
                   glitch_tolerance: float = 0.05, noise_floor_m: float = 0.0,
                   n_reversals: int = 1, eq10: str = 'lobe',
                   rounding_m: float = 0.0) -> TuningResult:
    """Tune (tau_s, g_s) for one reversal window by Fig. 8, relaxing (5) when needed.

    tau [s]: time since the reversal, on the grid k Ts from 0 (one window, up to the next
    reversal); e_c [m]: the conventional error there, original sign (e = r - x); direction:
    +1 / -1 of that reversal. step_model: 'continuous' (eq. 9) or 'sampled'. relaxation, when
    (10)-(12) has no solution:

    * 'cutoff': (10) ignores e_c after a cut-off, the largest on the Ts grid with a solution
      ((11) is still checked over the whole window);
    * 'inverse': the (tau_s, g_s) of (12) with the smallest inverse response max e_p subject
      to (11);
    * 'glitch': the same subject to min e_p >= -(1 + glitch_tolerance) e_q;
    * 'none': raise TuningError.

    eq10: 'lobe' or 'window' (module docstring); noise_floor_m [m] >= 0: samples below it are
    ignored by (10) and end the lobe; rounding_m [m] >= 0: half an encoder count when the
    positions are quantized. n_reversals: how many windows were averaged into e_c (reported).
    """
    direction = _check_direction(direction)
    _check_options(step_model, relaxation, glitch_tolerance, noise_floor_m, eq10, rounding_m)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    e_c = np.asarray(e_c, dtype=float).reshape(-1)
    if tau.size != e_c.size:
        raise TuningError(f'tau has {tau.size} samples, e_c {e_c.size}')
    if not (np.all(np.isfinite(tau)) and np.all(np.isfinite(e_c))):
        raise TuningError('tau and e_c must be finite')
    if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
        raise TuningError(f'sample_period_s must be finite and > 0, got {sample_period_s!r}')
    grid = np.arange(tau.size) * sample_period_s
    if tau.size and np.max(np.abs(tau - grid)) > _GRID_FRACTION * sample_period_s:
        raise TuningError('tau must be the grid k Ts from the reversal (k = 0, 1, ...)')
    e_us = _unit_step(design, nominal_model, sample_period_s, max(tau.size, 1), step_model)
    return _tune_window(e_c, direction, e_us, sample_period_s, step_model, relaxation,
                        glitch_tolerance, noise_floor_m, n_reversals, eq10, rounding_m)


# The whole-trace entries (the controller's bookkeeping) live in trace_windows, which uses the
# procedure above; importable from here as before.
from .trace_windows import TraceWindows, split_reversals, tune_trace  # noqa: E402

