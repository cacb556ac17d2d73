"""Measure the friction identification; prints the figures of the report.

    source ros2_ws/install/setup.bash && python tests/identification_accuracy.py [--sweep]

Per scenario (default, default + 1.5 nm encoder noise, experiment): the identification motion
run in mode none, identified from the current and the encoder only, then
* max |identified - plant branch| / Tc over 0..10 um per direction (mirrored), and of the
  odd-symmetric table against the symmetric branch (the mean Tc);
* against the plant's own period-mean friction at the same samples (what the identification
  estimates; differs from the branch formula on the two-inertia stage);
* the conventional compensation's glitch and inverse response with the identified table and
  with the scenario's table (the model's on default; the nominal, 18 % high, on experiment).
``--sweep``: the motion choice, amplitude and frequency against the error, with the exact
nominal model and with J_n + 20 %, D_n + 50 %.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from identification_data import scenario_with  # noqa: E402

from qg_common.scenario import load_scenario, scenario_directory  # noqa: E402
from qg_controller.friction_table import FrictionTable  # noqa: E402
from qg_plant_sim.friction import directional_branch_torque_nm  # noqa: E402
from qg_stack.closed_loop import scenario_friction_table, simulate  # noqa: E402
from qg_tuner.evaluation import reversal_metrics  # noqa: E402
from qg_tuner.friction_identification import (  # noqa: E402
    IdentificationError,
    IdentificationModel,
    identification_motion,
    identify_friction,
    motion_figures,
    recording_from_samples,
)

D = np.arange(0.0, 10e-6 + 1e-12, 1e-8)


def branch(scenario, direction):
    f = scenario.plant.friction
    return direction * directional_branch_torque_nm(D, direction, f.tc_positive_nm,
                                                    f.tc_negative_nm, f.pre_rolling_displacement_m,
                                                    f.shape_exponent)


def identify_run(run, scenario, model=None):
    k = np.arange(run.t_s.size)
    recording = recording_from_samples(k, run.position_m, k, run.current_total_a,
                                       scenario.sample_period_s, source=scenario.name)
    return identify_friction(recording, model or IdentificationModel.from_scenario(scenario))


def conventional_metrics(scenario, table):
    run = simulate(scenario, 'conventional', friction_table=table)
    return reversal_metrics(run, scenario.sample_period_s)


def measure(name, scenario):
    motion = identification_motion(scenario)
    started = time.perf_counter()
    run = simulate(motion.apply(scenario), 'none')
    simulated = time.perf_counter() - started
    started = time.perf_counter()
    result = identify_run(run, scenario)
    identified = time.perf_counter() - started
    f = scenario.plant.friction
    tc = f.coulomb_torque_nm
    print(f'== {name}: motion {motion.describe()}')
    print(f'   run {motion.duration_s:g} s simulated in {simulated:.1f} s, identified in '
          f'{identified:.2f} s; Tc identified {result.coulomb_torque_nm:.4f} N m (plant mean '
          f'{tc:.4f}), width {result.pre_rolling_width_m * 1e6:.2f} um (plant '
          f'{f.pre_rolling_displacement_m * 1e6:.2f}), residual {result.residual_rms_nm:.4g} N m '
          f'= {result.residual_fraction:.3%} of Tc, direction offset '
          f'{result.direction_offset_nm:+.4f} N m')
    samples = result.samples
    truth = samples.direction * run.friction_nm[samples.period]
    for direction in (1, -1):
        curve = np.interp(D, result.grid_m, result.curves_nm[direction])
        error = np.abs(curve - branch(scenario, direction))
        mask = samples.direction == direction
        vs_period = np.abs(samples.torque_nm[mask] - truth[mask])
        inside = samples.displacement_m[mask] <= 10e-6
        print(f'   {"to +x" if direction > 0 else "to -x"}: max |error| / Tc over 0..10 um '
              f'{error.max() / tc:.4%} (at {D[np.argmax(error)] * 1e6:.2f} um); samples vs the '
              f'plant\'s period-mean friction: RMS {np.sqrt(np.mean(vs_period[inside] ** 2)) / tc:.4%}, '
              f'max {vs_period[inside].max() / tc:.4%} of Tc')
    symmetric = directional_branch_torque_nm(D, 1, tc, tc, f.pre_rolling_displacement_m,
                                             f.shape_exponent)
    table_error = np.abs(result.table_at(D) - symmetric)
    print(f'   table (odd-symmetric) vs symmetric branch (Tc mean): max {table_error.max() / tc:.4%}')
    identified_table = FrictionTable(result.displacement_m, result.torque_nm)
    with_identified = conventional_metrics(scenario, identified_table)
    with_model = conventional_metrics(scenario, scenario_friction_table(scenario))
    for a, b in zip(with_identified, with_model):
        print(f'   conventional, reversal at {a.t_s:.1f} s ({a.direction:+d}): glitch '
              f'{a.glitch_m * 1e6:.4f} um identified vs {b.glitch_m * 1e6:.4f} um scenario table '
              f'({a.glitch_m / b.glitch_m - 1:+.2%}); inverse {a.inverse_peak_m * 1e6:.4f} vs '
              f'{b.inverse_peak_m * 1e6:.4f} um ({a.inverse_peak_m / b.inverse_peak_m - 1:+.2%})')


def sweep():
    scenario = load_scenario()
    tc = scenario.plant.friction.coulomb_torque_nm
    exact = IdentificationModel.from_scenario(scenario)
    wrong = dataclasses.replace(exact, inertia_kgm2=1.2 * exact.inertia_kgm2,
                                viscosity_nms_per_rad=1.5 * exact.viscosity_nms_per_rad)
    print('A [um]  f [Hz]  J_n a/R  D_n v/R  samples  run [s]  max err exact  J+20%,D+50%  '
          'inertia removed')
    for amplitude, frequency in ((50e-6, 0.25), (50e-6, 0.5), (50e-6, 1.0), (50e-6, 2.0),
                                 (50e-6, 5.0), (20e-6, 0.8), (200e-6, 0.25), (5e-3, 1.0)):
        motion = motion_figures(scenario, amplitude, frequency, 4)
        run = simulate(motion.apply(scenario), 'none')
        cells = []
        removed = float('nan')
        for model in (exact, wrong):
            try:
                result = identify_run(run, scenario, model)
            except IdentificationError as exc:
                cells.append(f'error ({str(exc).split(": ", 1)[1][:30]})')
                continue
            worst = max(np.abs(np.interp(D, result.grid_m, result.curves_nm[s])
                               - branch(scenario, s)).max() for s in (1, -1))
            cells.append(f'{worst / tc:.3%}')
            if model is exact:
                removed = result.max_inertia_torque_nm / tc
        print(f'{amplitude * 1e6:6g}  {frequency:6g}  {motion.inertia_torque_nm / tc:7.2%}  '
              f'{motion.viscous_torque_pre_rolling_nm / tc:7.2%}  '
              f'{motion.samples_over_pre_rolling:7.0f}  {motion.duration_s:7g}  {cells[0]:>13}  '
              f'{cells[1]:>11}  {removed:10.2%}')


def main():
    if '--sweep' in sys.argv[1:]:
        sweep()
        return
    measure('default', load_scenario())
    measure('default + encoder noise 1.5 nm',
            scenario_with(plant={'encoder_noise_std_m': 1.5e-9, 'encoder_noise_seed': 3}))
    measure('experiment', load_scenario(scenario_directory() / 'experiment.yaml'))


if __name__ == '__main__':
    main()
