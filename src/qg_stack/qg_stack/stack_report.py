"""What run_stack reports: each case read back from its bag, the table, the JSON summary.

Metrics per case and reversal (glitch and inverse response as magnitudes, RMS) come from
``qg_tuner.evaluation`` on the recorded /tracking_error, the substep friction for the figures
from /plant/diagnostics; the summary is the ``--json`` output of run_stack.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Mapping, Optional, Tuple

from qg_common.directions import direction_label
from qg_common.scenario import Scenario
from qg_recording.axis_recording import AxisRecording
from qg_tuner.evaluation import ReversalMetrics, metrics_table

__all__ = ['read_cases', 'metrics_text', 'summary', 'tuned_step_text']


def read_cases(bags: Mapping[str, Path], sample_period_s: float, namespace: Optional[str] = None
               ) -> Tuple[Dict[str, AxisRecording], Dict[str, List[ReversalMetrics]]]:
    """Each case's trace (for the figures) and metrics per reversal, from its bag (the
    graph's topics under ``namespace``, run_stack --namespace)."""
    from qg_common.topics import PLANT_DIAGNOSTICS_TOPIC, TRACKING_ERROR_TOPIC, absolute_topic
    from qg_recording.bag import read_graph_topics, with_plant_diagnostics
    from qg_tuner.evaluation import reversal_metrics

    traces, metrics = {}, {}
    tracking_topic = absolute_topic(TRACKING_ERROR_TOPIC, namespace)
    diagnostics_topic = absolute_topic(PLANT_DIAGNOSTICS_TOPIC, namespace)
    for case, bag in bags.items():
        read, diagnostics = read_graph_topics(bag, [tracking_topic], [diagnostics_topic])
        trace, diag = read[tracking_topic], diagnostics[diagnostics_topic]
        traces[case] = trace if diag is None else with_plant_diagnostics(trace, diag)
        metrics[case] = reversal_metrics(trace, sample_period_s)
    return traces, metrics


def metrics_text(metrics: Mapping[str, List[ReversalMetrics]]) -> str:
    """The table per case and reversal, with its heading."""
    return ('\nPer reversal (glitch and inverse response as magnitudes; tau after the reversal):\n'
            + metrics_table(metrics))


def summary(scenario: Scenario, metrics: Mapping[str, List[ReversalMetrics]], tuning: List[dict],
            bags: Mapping[str, Path], figures: List[Path],
            recorder_reports: Mapping[str, List[str]], steps: int) -> dict:
    """The ``--json`` summary: metrics [um, s], the tuning, where the results are."""
    return {
        'scenario': scenario.name,
        'cases': {case: {'reversals': [m.as_json() for m in rows]} for case, rows in metrics.items()},
        'tuning': [{'direction': row['direction'], 'tau_s': row['tau_s'], 'g_s_a': row['g_s_a'],
                    'relaxed': row['relaxed'], 'relaxation': row['relaxation'],
                    'tau_q_s': row['tau_q_s'], 'e_q_um': row['e_q_m'] * 1e6,
                    'tau_i_s': row['tau_i_s'], 'method': row['method']} for row in tuning],
        'bags': {case: str(path) for case, path in bags.items()},
        'figures': [str(p) for p in figures],
        'recorder': dict(recorder_reports),
        'steps_per_case': steps,
    }


def tuned_step_text(tuning: List[dict]) -> str:
    """The tuned (tau_s [ms], g_s [A]) per reversal direction, beside the paper's."""
    lines = ['\nTuned step per reversal direction (the paper: 0.1379 A at 9 ms in simulation, '
             'Section V-A; 1.73 A at 5 ms on the real stage, Section V-B):']
    for row in tuning:
        lines.append(f'  {direction_label(row["direction"])}: tau_s = '
                     f'{row["tau_s"] * 1e3:.0f} ms, g_s = {row["g_s_a"]:.4f} A, relaxed: '
                     f'{row["relaxation"] if row["relaxed"] else "no"}')
    return '\n'.join(lines)
