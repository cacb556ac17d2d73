"""The per-sample control law of Fig. 4, without ROS.

At sample k (t = k Ts), with the encoder position x_k [m]:

    r_k    = r(k Ts)                                    reference [m]
    e_k    = r_k - x_k                                  tracking error [m]
    u_fb   = C_FB(z) e_k                                Tustin PID of eq. (6) [A]
    u_ff   = C_FF(k)                                    multirate feedforward [A]
    u_fric = T_rf_hat(|r_k - r_rev|, d) / K_T           friction table read with the reference
    u_step = -d g_s / 2 once tau = t - t_rev >= tau_s  injected step (mode 'proposed'; the
                                                        'square' waveform, see step_injection)
                                                        (tau_s, g_s): fixed per direction, or
                                                        from a table over the reversal's
                                                        acceleration when one is set
             - d w_d[tau / Ts]                          plus a learned correction when one is
                                                        set (learned_correction; not after
                                                        the start of motion)
    u      = clip(u_ff + u_fb + u_fric + u_step, +-current_limit_a)
    u      = 0 from the first sample with |e_k| > following_error_limit_m on (latched)

(t_rev, r_rev, d) is the last reversal of the reference at or before t (the start of motion at
t = 0 counts, direction +1: the stage starts at rest after a move in -x). The output is held by
the plant's ZOH over [k Ts, (k+1) Ts]. Modes: 'none' (no friction compensation),
'conventional' (u_fric), 'proposed' (u_fric + u_step).

Call ``update`` with consecutive k from 0 (the PID has state); ``reset`` restarts. A controller
may also start at any k (a controller restarted in a run in progress): the feedforward, the
reference and the friction table are functions of k, only the PID starts from rest.

Limits: |u| <= current_limit_a whatever the inputs (a NaN sum from an overflowing state commands
0 A). With ``following_error_limit_m`` > 0 (default 0: off; the node's default is 1 mm), the
first sample with |e| above it stops the motion, as a servo drive's following-error alarm: that
sample and every later one command 0 A with every part zero, ``limited`` and ``stopped`` set, and
the PID is no longer stepped (no wind-up), until ``reset``. ``following_error_alarm`` says where.

The reference is any of qg_controller.reference (the paper's cosine, one axis of a circle).
With a step-injection table (``set_step_injection_table``) the step of each reversal is the
table's at the reference's acceleration at that reversal, evaluated once per reversal; without
one (the default) the fixed injections of ``set_step_injection`` apply.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

from qg_common.scenario import Scenario

from . import friction_table as friction_table_module
from .design import PidDesign, design_from_scenario
from .errors import ControllerError
from .feedback import ParallelPid, parallel_pid
from .feedforward import MultirateFeedforward
from .following_error import FollowingErrorAlarm, validate_following_error_limit
from .friction_table import FrictionTable
from .learned_correction import LearnedCorrection, LearnedCorrectionError
from .reference import Reference
from .reference import from_scenario as reference_from_scenario
from .step_injection import (
    WAVEFORMS,
    StepInjection,
    StepInjectionError,
    StepInjectionSet,
    StepInjectionTable,
    validate_step_injection,
)

__all__ = ['ControllerError', 'ControlOutput', 'Controller', 'MODES',
           'MAX_FRICTION_TABLE_TIME_OFFSET_S', 'validate_friction_table_time_offset']

MODES = ('none', 'conventional', 'proposed')

# Any real encoder reading is far inside this; NaN and +-inf are not (would poison the PID).
_POSITION_BOUND_M = 1e6


class ControlOutput(NamedTuple):
    """One sample of the control law. Positions/errors [m], currents [A], time [s].

    current_total_a is the commanded current after the limit; limited tells whether the limit cut it.
    reversal_direction is +1 / -1 (sign of the reference velocity after the last reversal).
    stopped: the following-error alarm is latched; every current is 0 and limited is True.
    """

    reference_m: float
    position_m: float
    error_m: float
    current_feedforward_a: float
    current_feedback_a: float
    current_friction_compensation_a: float
    current_step_injection_a: float
    current_total_a: float
    limited: bool
    time_since_reversal_s: float
    reversal_direction: int
    stopped: bool = False


MAX_FRICTION_TABLE_TIME_OFFSET_S = 0.01


def validate_friction_table_time_offset(offset_s: float) -> Optional[str]:
    """None if ``offset_s`` [s] is a usable friction-table time offset, else the reason."""
    if isinstance(offset_s, bool) or not isinstance(offset_s, (int, float)) \
            or not math.isfinite(offset_s):
        return f'friction_table_time_offset_s must be a finite number, got {offset_s!r}'
    if not 0.0 <= offset_s <= MAX_FRICTION_TABLE_TIME_OFFSET_S:
        return (f'friction_table_time_offset_s must be within [0, '
                f'{MAX_FRICTION_TABLE_TIME_OFFSET_S:g}] s, got {offset_s!r}')
    return None


class Controller:
    """Feedforward + PID + friction table + injected step, one ``update`` per sample."""

    def __init__(self, scenario: Scenario, mode: str,
                 step_injections: Optional[StepInjectionSet] = None,
                 friction_table: Optional[FrictionTable] = None,
                 inject_at_start: bool = True, step_waveform: str = 'square',
                 following_error_limit_m: float = 0.0,
                 friction_table_time_offset_s: float = 0.0,
                 step_injection_table: Optional[StepInjectionTable] = None,
                 anti_windup: bool = True,
                 learned_correction: Optional[LearnedCorrection] = None) -> None:
        """mode in MODES. step_injections: used in mode 'proposed' (None: none yet).
        friction_table: None reads the file named by the scenario (controller.friction_table_file).
        step_waveform: 'square' or 'step', see qg_controller.step_injection.
        inject_at_start: apply the to-positive injection after the start anchor too (the start
        from rest after a move in -x is a reversal to +x for the friction).
        following_error_limit_m: stop the motion when |e| exceeds it [m]; 0 disables.
        friction_table_time_offset_s: read the table at the reference of t_k + offset [s]
        (0: the paper's conventional compensation; see ``set_friction_table_time_offset``).
        step_injection_table: (tau_s, g_s) over the reversal's acceleration, used in mode
        'proposed' instead of step_injections (see ``set_step_injection_table``).
        anti_windup: the PID's integrator stops while the current limit clips in the
        direction it integrates (conditional integration; False: the plain PID, for
        comparison). learned_correction: added to the step in mode 'proposed' (see
        ``set_learned_correction``)."""
        if mode not in MODES:
            raise ControllerError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        reason = validate_following_error_limit(following_error_limit_m)
        if reason is not None:
            raise ControllerError(reason)
        self._following_error_limit_m = float(following_error_limit_m)
        # inf when disabled, so that the hot path has one comparison and no branch on "enabled"
        self._error_bound_m = self._following_error_limit_m or math.inf
        self._stopped = False
        self.following_error_alarm: Optional[FollowingErrorAlarm] = None
        self.scenario = scenario
        self.mode = mode
        self.sample_period_s = float(scenario.sample_period_s)
        self.current_limit_a = float(scenario.controller.current_limit_a)
        self.inject_at_start = bool(inject_at_start)
        if step_waveform not in WAVEFORMS:
            raise ControllerError(f'step_waveform must be one of {", ".join(WAVEFORMS)}, '
                                  f'got {step_waveform!r}')
        self.step_waveform = step_waveform
        self.design: PidDesign = design_from_scenario(scenario)
        self.reference: Reference = reference_from_scenario(scenario)
        self.feedforward = MultirateFeedforward(scenario.nominal_model, self.sample_period_s,
                                                self.reference)
        self.friction_table: FrictionTable = (friction_table if friction_table is not None
                                              else friction_table_module.from_scenario(scenario))
        # The parallel form of the Tustin PID (the same transfer function as pid_filter's
        # DF-II-T, to rounding), so that its integrator can stop while the limit clips.
        self._pid: ParallelPid = parallel_pid(self.design)
        self._anti_windup = bool(anti_windup)
        self._inv_torque_constant = 1.0 / scenario.nominal_model.torque_constant_nm_per_a
        self._compensate = mode != 'none'
        self._inject = mode == 'proposed'
        self._table_offset_s = 0.0
        self.set_friction_table_time_offset(friction_table_time_offset_s)
        self._injections = StepInjectionSet()
        if step_injections is not None:
            for direction in (1, -1):
                self.set_step_injection(direction, step_injections.for_direction(direction))
        self._table: Optional[StepInjectionTable] = None
        self._table_key = None
        self._table_injections = StepInjectionSet()
        if step_injection_table is not None:
            self.set_step_injection_table(step_injection_table)
        self._learned: Optional[LearnedCorrection] = None
        if learned_correction is not None:
            self.set_learned_correction(learned_correction)

    # -- configuration ----------------------------------------------------------
    @property
    def step_injections(self) -> StepInjectionSet:
        return self._injections

    def set_step_injection(self, direction: int, injection: Optional[StepInjection]) -> None:
        """Replace the injection of reversals of ``direction`` (+1 / -1); None removes it.

        Raises StepInjectionError (a ValueError) with the reason and keeps the old value when
        the injection is invalid (non-finite, tau_s < 0, |g_s| above the current limit).
        """
        if direction not in (1, -1):
            raise StepInjectionError(f'direction must be +1 or -1, got {direction!r}')
        if injection is not None:
            if not isinstance(injection, StepInjection):
                raise StepInjectionError(f'expected a StepInjection, got {type(injection).__name__}')
            reason = validate_step_injection(injection.tau_s, injection.g_s_a, self.current_limit_a)
            if reason is not None:
                raise StepInjectionError(reason)
        self._injections = self._injections.with_direction(direction, injection)

    @property
    def step_injection_table(self) -> Optional[StepInjectionTable]:
        """The table over the reversal's acceleration in use (None: the fixed injections)."""
        return self._table

    def set_step_injection_table(self, table: Optional[StepInjectionTable]) -> None:
        """Use (tau_s, g_s) from ``table`` at each reversal's acceleration (mode 'proposed');
        None goes back to the fixed injections of ``set_step_injection``.

        The table is read at each reversal with the reference's acceleration there
        (``reference.reversal_acceleration_mps2``), once per reversal; a direction without points
        has no injection. Both levels of the square waveform come from the table at that
        reversal's acceleration: exact when consecutive reversals share one acceleration (the
        cosine, a circle at constant feed); where the acceleration changes from one reversal to
        the next, the held level changes at the reversal by half the table's difference.
        Raises StepInjectionError (a ValueError) with the reason and keeps the last good table
        when ``table`` is not a StepInjectionTable or a g_s exceeds the current limit.
        """
        if table is not None:
            if not isinstance(table, StepInjectionTable):
                raise StepInjectionError(f'expected a StepInjectionTable, got {type(table).__name__}')
            reason = table.check(self.current_limit_a)
            if reason is not None:
                raise StepInjectionError(reason)
        self._table = table
        self._table_key = None

    @property
    def learned_correction(self) -> Optional[LearnedCorrection]:
        return self._learned

    def set_learned_correction(self, correction: Optional[LearnedCorrection]) -> None:
        """Add ``correction`` (qg_controller.learned_correction) after every reversal but the
        start of motion, in mode 'proposed'; None removes it. Raises LearnedCorrectionError
        (a ValueError) and keeps the last good one when it was learned at another sample
        period or a current exceeds the current limit."""
        if correction is not None:
            if not isinstance(correction, LearnedCorrection):
                raise LearnedCorrectionError(
                    f'expected a LearnedCorrection, got {type(correction).__name__}')
            reason = correction.check(self.current_limit_a, self.sample_period_s)
            if reason is not None:
                raise LearnedCorrectionError(reason)
        self._learned = correction

    def _injections_of(self, rev) -> StepInjectionSet:
        """The table's injections at the acceleration of reversal ``rev`` (cached per reversal)."""
        key = (rev.time_s, rev.direction, rev.is_start)
        if key != self._table_key:
            self._table_injections = self._table.injections_at(
                self.reference.reversal_acceleration_mps2(rev))
            self._table_key = key
        return self._table_injections

    def set_friction_table_time_offset(self, offset_s: float) -> None:
        """Read the friction table at the reference's displacement from its last reversal at
        t_k + offset_s [s] instead of t_k (a compensation time offset, as drives offer).

        The ZOH holds each sample's compensation over the period, about a delay of Ts/2; a lead
        of that size centres the held value on the friction it cancels. The reference is known
        ahead, so the read is exact. Raises ControllerError (keeping the old value) outside
        [0, MAX_FRICTION_TABLE_TIME_OFFSET_S] or for a non-finite value.
        """
        reason = validate_friction_table_time_offset(offset_s)
        if reason is not None:
            raise ControllerError(reason)
        self._table_offset_s = float(offset_s)

    @property
    def friction_table_time_offset_s(self) -> float:
        return self._table_offset_s

    def set_mode(self, mode: str) -> None:
        """Switch the friction compensation live ('none' / 'conventional' / 'proposed').

        The PID state is kept (no bump in the feedback); raises ControllerError for an
        unknown mode and keeps the old one.
        """
        if mode not in MODES:
            raise ControllerError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.mode = mode
        self._compensate = mode != 'none'
        self._inject = mode == 'proposed'

    def reset(self) -> None:
        """Zero the PID state and clear a following-error alarm (start a new run from k = 0)."""
        self._pid.reset()
        self._stopped = False
        self.following_error_alarm = None

    @property
    def following_error_limit_m(self) -> float:
        """|e| above this [m] stops the motion (0: never); fixed at construction."""
        return self._following_error_limit_m

    @property
    def stopped(self) -> bool:
        """True once the following-error alarm latched (0 A is commanded until ``reset``)."""
        return self._stopped

    @property
    def pid_state(self):
        """The PID filter state (for diagnostics / checkpoints)."""
        return self._pid.state

    # -- hot path ---------------------------------------------------------------
    def update(self, k: int, measured_position_m: float) -> ControlOutput:
        """The current [A] to hold over [k Ts, (k+1) Ts] given the position x_k [m].

        Raises ControllerError for a non-finite position, before touching the PID state.
        """
        if not -_POSITION_BOUND_M < measured_position_m < _POSITION_BOUND_M:
            raise ControllerError(f'measured position must be finite, got {measured_position_m!r}')
        t = k * self.sample_period_s
        reference = self.reference
        r = reference.position_m(t)
        e = r - measured_position_m
        bound = self._error_bound_m
        if self._stopped or not -bound <= e <= bound:
            return self._stop(k, t, r, measured_position_m, e)
        u_fb = self._pid.step(e)
        u_ff = self.feedforward.current_a(k)
        rev = reference.last_reversal(t)
        direction = rev.direction
        tau = t - rev.time_s
        u_fric = 0.0
        u_step = 0.0
        if self._compensate:
            offset = self._table_offset_s
            if offset:
                table_t = t + offset
                table_rev = reference.last_reversal(table_t)
                disp = reference.position_m(table_t) - table_rev.position_m
                table_direction = table_rev.direction
            else:
                disp = r - rev.position_m
                table_direction = direction
            u_fric = self.friction_table.torque_nm(disp if disp >= 0.0 else -disp,
                                                   table_direction) * self._inv_torque_constant
            if self._inject and (self.inject_at_start or not rev.is_start):
                injections = self._injections if self._table is None else self._injections_of(rev)
                u_step = injections.current_a(tau, direction, self.step_waveform, rev.is_start)
                if self._learned is not None and not rev.is_start:
                    u_step += self._learned.current_a(tau, direction)
        total = u_ff + u_fb + u_fric + u_step
        limit = self.current_limit_a
        limited = False
        if total > limit:
            total, limited = limit, True
            if self._anti_windup:
                self._pid.hold_integrator(1.0)
        elif total < -limit:
            total, limited = -limit, True
            if self._anti_windup:
                self._pid.hold_integrator(-1.0)
        elif total != total:  # NaN from an overflowing state: command nothing rather than NaN
            total, limited = 0.0, True
        return ControlOutput(r, measured_position_m, e, u_ff, u_fb, u_fric, u_step, total,
                             limited, tau, direction)

    def _stop(self, k: int, t: float, r: float, x: float, e: float) -> ControlOutput:
        """The drive is disabled: 0 A, the PID left alone; the first call latches the alarm."""
        if not self._stopped:
            self._stopped = True
            self.following_error_alarm = FollowingErrorAlarm(k, t, e,
                                                             self._following_error_limit_m)
        rev = self.reference.last_reversal(t)
        return ControlOutput(r, x, e, 0.0, 0.0, 0.0, 0.0, 0.0, True, t - rev.time_s,
                             rev.direction, True)
