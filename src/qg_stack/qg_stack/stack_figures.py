"""run_stack's figures: the overview, and Fig. 9 / Fig. 6(d)-(f) around the reversals.

The reversals shown are those after the first cycle (the metrics count from there too, once
the injected square wave is at full height), at most five figures in all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Mapping

from qg_common.scenario import Scenario
from qg_recording.axis_recording import AxisRecording
from qg_tuner.evaluation import ReversalMetrics

__all__ = ['draw_figures', 'MAX_FIGURES', 'FRICTION_CASES']

MAX_FIGURES = 7
FRICTION_CASES = ('none', 'conventional', 'proposed')


def draw_figures(traces: Dict[str, AxisRecording], metrics: Mapping[str, List[ReversalMetrics]],
                 scenario: Scenario, fig_dir: Path) -> List[Path]:
    """PNG files in ``fig_dir`` (created); the reversals are those of the conventional case."""
    from qg_tuner.figures import compensation_figure, error_figure, friction_figure, overview_figure

    fig_dir.mkdir(exist_ok=True)
    reversals = [m.t_s for m in metrics['conventional']]
    figures = [overview_figure(traces, reversals, fig_dir / 'overview.png')]
    for m in metrics['conventional']:
        if m.t_s < 1.0 / scenario.reference.frequency_hz - 1e-9 and len(reversals) > 2:
            continue
        stem = f'reversal_{m.t_s:.3f}s'.replace('.', 'p')
        figures.append(error_figure(traces, m.t_s, m.direction, fig_dir / f'error_{stem}.png'))
        figures.append(compensation_figure(traces, m.t_s, fig_dir / f'compensation_{stem}.png'))
        friction = friction_figure({c: traces[c] for c in FRICTION_CASES if c in traces}, m.t_s,
                                   fig_dir / f'friction_{stem}.png')
        if friction is not None:
            figures.append(friction)
        if len(figures) >= MAX_FIGURES:
            break
    return figures
