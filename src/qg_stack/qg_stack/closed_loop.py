"""Controller core and plant core in one process: the reference run of the node graph.

Per sample k: read the encoder x_k (quantized), u_k = controller.update(k, x_k), then step the
plant over [k Ts, (k+1) Ts] with u_k held (ZOH). The node graph does the same over ROS topics in
lockstep, so both must give the same numbers.
"""

from __future__ import annotations

import copy
from typing import Callable, Optional, Tuple

import numpy as np

from qg_common.scenario import Scenario
from qg_controller.friction_table import FrictionTable
from qg_controller.law import Controller
from qg_controller.learned_correction import LearnedCorrection
from qg_controller.step_injection import StepInjectionSet
from qg_plant_sim.factory import simulator_from_scenario
from qg_plant_sim.friction_table_writer import model_friction_table
from qg_recording.axis_recording import AxisRecording

__all__ = ['default_simulator', 'scenario_friction_table', 'simulate', 'default_steps',
           'paused_loop', 'error_after']

SimulatorFactory = Callable[[Scenario], object]


def default_simulator(scenario: Scenario):
    """The simulated stage of the scenario (the same factory the plant node uses)."""
    return simulator_from_scenario(scenario)


def scenario_friction_table(scenario: Scenario) -> FrictionTable:
    """The controller's table: the scenario's file, or for a scenario without one (built in
    memory by a test or a sweep) the table of its ``friction_model``, as the plant tool writes it."""
    if scenario.controller.friction_table_file:
        from qg_controller.friction_table import load_table
        return load_table(scenario.controller.friction_table_file)
    return FrictionTable(*model_friction_table(scenario.friction_model,
                                               scenario.controller.friction_table_resolution_m))


def default_steps(scenario: Scenario) -> int:
    """Samples covering the reference: round(duration / Ts)."""
    return int(round(scenario.reference.duration_s / scenario.sample_period_s))


def _at_rest(scenario: Scenario, mode: str, step_injections: Optional[StepInjectionSet],
             learned_correction: Optional[LearnedCorrection],
             friction_table: Optional[FrictionTable] = None, step_waveform: str = 'square',
             friction_table_time_offset_s: float = 0.0,
             simulator_factory: Optional[SimulatorFactory] = None) -> Tuple[Controller, object]:
    """The controller and the plant of a run, before its first sample."""
    if friction_table is None:
        friction_table = scenario_friction_table(scenario)
    controller = Controller(scenario, mode, step_injections=step_injections,
                            friction_table=friction_table,
                            step_waveform=step_waveform,
                            friction_table_time_offset_s=friction_table_time_offset_s,
                            learned_correction=learned_correction)
    return controller, (simulator_factory or default_simulator)(scenario)


def simulate(scenario: Scenario, mode: str, steps: Optional[int] = None,
             step_injections: Optional[StepInjectionSet] = None,
             simulator_factory: Optional[SimulatorFactory] = None,
             friction_table: Optional[FrictionTable] = None,
             record_substeps: bool = False,
             step_waveform: str = 'square',
             friction_table_time_offset_s: float = 0.0,
             learned_correction: Optional[LearnedCorrection] = None) -> AxisRecording:
    """Run ``steps`` samples (default: the reference's duration) of mode 'none' /
    'conventional' / 'proposed'; the AxisRecording of the run, sample k at t = k Ts:

    the reference, the encoder's position (what the controller read) and e = r - x_encoder
    [m], every part of the current [A] and the controller's bookkeeping, as the controller
    publishes them on /tracking_error; and what only a simulation knows: position_true_m,
    friction_nm (the plant's friction averaged over [t, t + Ts], NaN if the simulator does
    not report it), friction_a = friction_nm / K_T, and with record_substeps the friction at
    every substep (friction_substeps_a, shape (steps, N)).

    learned_correction: added to the step in mode 'proposed' (qg_controller.learned_correction).

    simulator_factory(scenario) -> object with step(current_a), position_m,
    encoder_position_m and optionally last_period_friction_nm (a sequence of N torques).
    """
    controller, plant = _at_rest(scenario, mode, step_injections, learned_correction,
                                 friction_table, step_waveform, friction_table_time_offset_s,
                                 simulator_factory)
    n = default_steps(scenario) if steps is None else int(steps)
    if n < 0:
        raise ValueError(f'steps must be >= 0, got {steps!r}')

    names = ('r', 'x_true', 'x_encoder', 'e', 'current_feedforward_a', 'current_feedback_a',
             'current_friction_compensation_a', 'current_step_injection_a', 'current_total_a',
             'tau', 'friction_nm')
    columns = {name: np.empty(n) for name in names}
    limited = np.zeros(n, dtype=bool)
    direction = np.zeros(n, dtype=np.int8)
    has_friction = hasattr(plant, 'last_period_friction_nm')
    substeps = None
    if record_substeps and has_friction:
        substeps = np.empty((n, len(plant.last_period_friction_nm)))

    # Local names: this loop is the whole cost of an offline run.
    r_, xt_, xe_, e_ = columns['r'], columns['x_true'], columns['x_encoder'], columns['e']
    uff_, ufb_, ufr_, ust_, u_ = (columns['current_feedforward_a'], columns['current_feedback_a'],
                                  columns['current_friction_compensation_a'],
                                  columns['current_step_injection_a'], columns['current_total_a'])
    tau_, fr_ = columns['tau'], columns['friction_nm']
    update = controller.update
    step = plant.step
    for k in range(n):
        x_true = plant.position_m
        x_meas = plant.encoder_position_m
        out = update(k, x_meas)
        step(out.current_total_a)
        r_[k] = out.reference_m
        xt_[k] = x_true
        xe_[k] = x_meas
        e_[k] = out.error_m
        uff_[k] = out.current_feedforward_a
        ufb_[k] = out.current_feedback_a
        ufr_[k] = out.current_friction_compensation_a
        ust_[k] = out.current_step_injection_a
        u_[k] = out.current_total_a
        limited[k] = out.limited
        tau_[k] = out.time_since_reversal_s
        direction[k] = out.reversal_direction
        if has_friction:
            period = plant.last_period_friction_nm
            fr_[k] = sum(period) / len(period)
            if substeps is not None:
                substeps[k, :] = period
        else:
            fr_[k] = np.nan

    k_t = scenario.plant.torque_constant_nm_per_a
    return AxisRecording(
        t_s=np.arange(n) * scenario.sample_period_s, reference_m=r_, error_m=e_,
        position_m=xe_, position_true_m=xt_, step=np.arange(n, dtype=np.int64),
        time_since_reversal_s=tau_, reversal_direction=direction, modes=(mode,) * n,
        current_feedforward_a=uff_, current_feedback_a=ufb_,
        current_friction_compensation_a=ufr_, current_step_injection_a=ust_,
        current_total_a=u_, current_limited=limited, friction_nm=fr_, friction_a=fr_ / k_t,
        friction_substeps_a=None if substeps is None else substeps / k_t,
        time_source='simulated time', source=f'the simulation of "{scenario.name}", {mode}')


PausedLoop = Tuple[int, Controller, object]


def paused_loop(scenario: Scenario, mode: str, k: int,
                step_injections: Optional[StepInjectionSet] = None,
                learned_correction: Optional[LearnedCorrection] = None) -> PausedLoop:
    """(k, the controller, the plant) after samples 0 .. k-1 of ``simulate`` with these
    arguments: what ``error_after`` continues, so that n samples from k cost n, not k + n."""
    controller, plant = _at_rest(scenario, mode, step_injections, learned_correction)
    for j in range(int(k)):
        plant.step(controller.update(j, plant.encoder_position_m).current_total_a)
    return int(k), controller, plant


def error_after(paused: PausedLoop, n: int, learned_correction: Optional[LearnedCorrection],
                reference_m: Optional[np.ndarray] = None, settled_m: float = 0.0,
                quiet_samples: int = 0, after: int = 0) -> np.ndarray:
    """e = r - x_encoder [m] at samples k .. k + n - 1 of a copy of ``paused`` (left as it
    was) run on with ``learned_correction`` from sample k: ``simulate``'s error there when
    the correction differs only after sample k. With ``reference_m`` (n samples: the error
    without the change): the run stops once, from sample ``after`` on, it has stayed within
    ``settled_m`` [m] of it for ``quiet_samples``, and the rest is the reference's."""
    k, controller, plant = copy.deepcopy(paused)
    controller.set_learned_correction(learned_correction)
    out = np.empty(int(n))
    quiet = 0
    for j in range(int(n)):
        step = controller.update(k + j, plant.encoder_position_m)
        plant.step(step.current_total_a)
        out[j] = step.error_m
        if reference_m is not None and j >= after:
            quiet = quiet + 1 if abs(out[j] - reference_m[j]) <= settled_m else 0
            if quiet_samples and quiet >= quiet_samples:
                out[j + 1:] = reference_m[j + 1:n]
                break
    return out
