"""Plant and controller as separate processes over DDS on simulated time (Section III).

The node graph must give exactly the numbers of the same cores run in one process, and
reproduce the shapes of Fig. 6: (a) without compensation a glitch of tens of um and no
inverse response; (b) with the conventional compensation a glitch under 1 um followed by
an inverse response of the opposite sign.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from graph_probe import GraphProbe  # noqa: E402

from qg_common.scenario import load_scenario  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402

STEPS = 700            # through the reversal at 0.5 s and 200 ms past it
REVERSAL_S = 0.5


def run_graph(ros_processes, mode: str) -> dict:
    probe = GraphProbe(ros_processes.domain_id)
    try:
        # GraphError (naming the log) unless the plant and the controller end with code 0.
        probe.graph(ros_processes, steps=STEPS, mode=mode, name_suffix=f'_{mode}').run(
            timeout_s=120.0, check=('plant', 'controller'))
        assert probe.spin_until(lambda: len(probe.errors) >= STEPS, timeout=30.0), \
            sorted(set(range(STEPS)) - set(probe.errors))[:10]
        msgs = [probe.errors[k] for k in range(STEPS)]
    finally:
        probe.close()
    return {
        'e': np.array([m.error_m for m in msgs]),
        'current_total_a': np.array([m.current_total_a for m in msgs]),
        'current_friction_compensation_a': np.array([m.current_friction_compensation_a for m in msgs]),
        'tau': np.array([m.time_since_reversal_s for m in msgs]),
        'mode': {m.mode for m in msgs},
    }


def around_reversal(e: np.ndarray, ts: float):
    k0 = int(round(REVERSAL_S / ts))
    window = e[k0:k0 + 200]
    return window, np.arange(window.size) * ts


@pytest.mark.parametrize('mode', ['none', 'conventional'])
def test_graph_equals_in_process_run_and_reproduces_fig6(ros_processes, mode):
    scenario = load_scenario()
    graph = run_graph(ros_processes, mode)
    offline = simulate(scenario, mode, steps=STEPS)
    assert graph['mode'] == {mode}
    # Same cores, same order of operations: bit-identical, not merely close.
    np.testing.assert_array_equal(graph['e'], offline.error_m)
    np.testing.assert_array_equal(graph['current_total_a'], offline.current_total_a)

    e, tau = around_reversal(graph['e'], scenario.sample_period_s)
    q = int(np.argmin(e))
    glitch_um, inverse_um = -e[q] * 1e6, e[q:].max() * 1e6
    if mode == 'none':
        # Fig. 6(b), black: the uncompensated rolling friction (4.8 A) gives tens of um ...
        assert 10.0 < glitch_um < 100.0
        # ... and the error returns without crossing zero (eq. 3 with one integrator):
        # anything above the 1 nm encoder resolution would be an inverse response.
        assert inverse_um < 0.01
    else:
        # Fig. 6(b)-(c), magenta: glitch under 1 um, then an inverse response of the
        # opposite sign, clearly above the encoder resolution (1 nm).
        assert 0.05 < glitch_um < 1.0
        assert inverse_um > 0.05
        assert tau[q] < tau[q + int(np.argmax(e[q:]))]
        # The table reached about Tc/K_T = 4.76 A.
        assert np.abs(graph['current_friction_compensation_a']).max() > 4.0
