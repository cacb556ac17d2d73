"""run_stack's time-offset trials each get a bag of their own, even two offsets that round to
the same microsecond (seen with --realtime: 0.5 ms, then 0.499606 ms; the second trial's bag
folder existed and run_stack stopped)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import qg_tuner.time_offset
from qg_stack import stack as stack_module
from qg_stack.stack import Stack


def test_trials_within_a_microsecond_get_bags_of_their_own(tmp_path, monkeypatch, scenario):
    cases = []

    def run_case(case, mode, controller_params, reported):
        cases.append((case, controller_params['friction_table_time_offset_s']))
        return tmp_path / case

    def secant(run, ts, conventional, max_runs):
        for offset_s in (0.0005, 0.000499606):
            run(offset_s)
        return SimpleNamespace(offset_s=0.000499606, trials=[])

    monkeypatch.setattr(stack_module, 'bag_trace', lambda bag, namespace=None: bag)
    monkeypatch.setattr(qg_tuner.time_offset, 'tune_time_offset', secant)
    fake = SimpleNamespace(scenario=scenario, bags={'conventional': Path('conventional')},
                           namespace=None, run_case=run_case)
    assert Stack.tune_time_offset(fake) == 0.000499606
    assert cases == [('time_offset_trial_500us', 0.0005),
                     ('time_offset_trial_500us_2', 0.000499606)]
    assert fake.bags['time_offset'] == tmp_path / 'time_offset_trial_500us_2'
