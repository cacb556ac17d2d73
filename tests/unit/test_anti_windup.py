"""The PID in parallel form: the same transfer function as the DF-II-T filter, and anti-windup."""

from __future__ import annotations

import math
import random

from qg_common.scenario import load_scenario
from qg_controller.design import design_from_scenario
from qg_controller.feedback import parallel_pid, pid_filter
from qg_controller.law import Controller
from qg_plant_sim.factory import simulator_from_scenario


def test_parallel_form_equals_the_transfer_function_to_rounding():
    design = design_from_scenario(load_scenario())
    old, new = pid_filter(design), parallel_pid(design)
    rng = random.Random(1)
    worst = scale = 0.0
    for _ in range(20000):
        e = rng.gauss(0.0, 1e-5)
        a, b = old.step(e), new.step(e)
        worst = max(worst, abs(a - b))
        scale = max(scale, abs(a))
    assert worst <= 1e-9 * scale, (worst, scale)


def _jam_then_release(anti_windup: bool, jam: bool = True):
    """A run whose command clips for 0.3 s (the axis held by a large disturbance), then free."""
    scenario = load_scenario()
    controller = Controller(scenario, 'none', anti_windup=anti_windup)
    sim = simulator_from_scenario(scenario)
    limit = controller.current_limit_a
    jam_a = -1.5 * limit                 # an external force the drive cannot overcome
    errors, clipped = [], 0
    for k in range(1200):
        out = controller.update(k, sim.encoder_position_m)
        clipped += out.limited
        disturbance = jam_a if jam and 100 <= k < 400 else 0.0
        sim.step(out.current_total_a + disturbance)
        errors.append(out.error_m)
    return errors, clipped


def test_conditional_integration_removes_the_windup_overshoot():
    with_aw, clipped_aw = _jam_then_release(True)
    without, clipped = _jam_then_release(False)
    assert clipped_aw > 100 and clipped > 100
    after = slice(400, 1200)
    over_aw = max(abs(e) for e in with_aw[after])
    over = max(abs(e) for e in without[after])
    # After the clip: the wound-up integrator overshoots much more than the held one.
    assert over_aw < 0.5 * over, (over_aw, over)
    # And it settles back onto the undisturbed run sooner.
    base, base_clipped = _jam_then_release(True, jam=False)
    assert base_clipped == 0
    late_aw = max(abs(a - b) for a, b in zip(with_aw[600:], base[600:]))
    late = max(abs(a - b) for a, b in zip(without[600:], base[600:]))
    assert late_aw < 0.5 * late, (late_aw, late)
    print(f'after the clip: overshoot {over_aw * 1e6:.1f} um with, {over * 1e6:.1f} um without '
          f'anti-windup; from 0.6 s {late_aw * 1e6:.2f} um vs {late * 1e6:.2f} um off the free run')
    assert all(math.isfinite(e) for e in with_aw)
