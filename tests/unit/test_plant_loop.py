"""The plant's loop without ROS: handshake, lockstep stepping, watchdog, real-time timeout."""

import pytest

from qg_plant_sim.lockstep import EXIT_CONTROLLER_LOST, SubscriberCount
from qg_plant_sim.plant_loop import LoopSettings, PlantIo, PlantLoop, held_while


class Sim:
    def __init__(self):
        self.step_index = 0
        self.currents = []

    def step(self, current_a):
        self.currents.append(current_a)
        self.step_index += 1


class Log:
    """A logger keeping (level, line) of every call: log.info(line), log.error(line), ..."""

    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda line: self.lines.append((level, line))


def make(mode='lockstep', subscribers=1, on_loss='wait', stop_after=0, controller=None):
    clock = [100.0]
    sim, log, sent = Sim(), Log(), []

    def spin_once(timeout_s):
        clock[0] += timeout_s
        if controller is not None:
            controller(loop, sent)

    io = PlantIo(publish_sample=lambda: sent.append(sim.step_index),
                 publish_diagnostics=lambda step, current, missed: None,
                 publish_status=lambda values: None,
                 subscriber_counts=lambda: [SubscriberCount('/encoder', subscribers, 1)],
                 spin_once=spin_once, stop_requested=lambda: False, clock=lambda: clock[0],
                 sleep=lambda s: clock.__setitem__(0, clock[0] + s))
    settings = LoopSettings(mode=mode, stop_after_steps=stop_after, real_time_factor=0.0,
                            realtime_warmup_steps=0, command_timeout_s=1.0,
                            on_controller_loss=on_loss, publish_diagnostics=True, other_axis=False)
    loop = PlantLoop(sim, settings, 1e-3, io, log)
    return loop, sim, log, sent, clock


def test_sample_zero_waits_for_the_subscribers_then_lockstep_runs_on_commands():
    answered = set()

    def controller(loop, sent):   # answers each sample once, with current = 0.1 * step
        if sent and sent[-1] not in answered:
            answered.add(sent[-1])
            loop.on_command(sent[-1], 0.1 * sent[-1])

    loop, sim, log, sent, clock = make(stop_after=5, controller=controller)
    assert loop.try_start(clock[0]) and sent == [0]
    assert loop.run() == 0
    assert sim.currents == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]
    assert sent == [0, 1, 2, 3, 4, 5]
    assert any('loop closed' in line for _, line in log.lines)
    assert not any(level == 'error' for level, _ in log.lines)
    assert log.lines[-1][1].startswith('lockstep: 5 steps, 0 missed deadlines, 0 dropped')


def test_no_subscriber_and_no_command_is_a_lost_controller_with_exit():
    loop, sim, log, sent, _ = make(subscribers=0, on_loss='exit')
    assert loop.run() == EXIT_CONTROLLER_LOST
    assert sent == [] and sim.step_index == 0
    assert any(level == 'error' and 'not every required subscriber matched (/encoder 0 of 1)'
               in line for level, line in log.lines)


def test_a_future_command_is_dropped_and_counted():
    loop, sim, log, sent, clock = make()
    loop.try_start(clock[0])
    loop.on_command(3, 1.0)
    assert loop.dropped_commands == 1 and sim.step_index == 0
    assert not loop.commands.has_command_for(0)


def test_real_time_takes_the_current_to_zero_after_the_timeout():
    loop, sim, log, sent, clock = make(mode='realtime')
    loop.try_start(clock[0])
    loop.on_command(0, 2.0)
    loop.loop_closed = True
    loop.housekeeping(clock[0] + 5.0)
    assert not loop.commanding and loop.command_timeouts == 1
    assert any('current taken to 0 A' in line for _, line in log.lines)


def test_held_while_holds_the_loop_then_runs_it_to_its_exit_code():
    advanced = []

    def loop():
        for wait in (1.0, 2.0):
            advanced.append(wait)
            yield wait
        return 7
    held = [True]
    steps = held_while(loop(), lambda: held[0], lambda: False, wait_s=0.5)
    assert [next(steps), next(steps)] == [0.5, 0.5] and advanced == []
    held[0] = False
    assert [next(steps), next(steps)] == [1.0, 2.0]
    with pytest.raises(StopIteration) as end:
        next(steps)
    assert end.value.value == 7


def test_held_while_closes_an_abandoned_loop_with_exit_code_0():
    closed = []

    def loop():
        try:
            while True:
                yield 1.0
        finally:
            closed.append(True)
    abandoned = [False]
    steps = held_while(loop(), lambda: True, lambda: abandoned[0])
    assert next(steps) == 0.05
    abandoned[0] = True
    with pytest.raises(StopIteration) as end:
        next(steps)
    assert end.value.value == 0 and closed == []      # never started: nothing to close
    started = [False]
    steps = held_while(loop(), lambda: False, lambda: abandoned[0] and started[0])
    assert next(steps) == 1.0
    started[0] = True
    with pytest.raises(StopIteration) as end:
        next(steps)
    assert end.value.value == 0 and closed == [True]
