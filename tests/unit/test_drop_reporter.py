"""qg_common.drop_reporter: the first ten drops of each kind logged, then every thousandth."""

from qg_common.drop_reporter import DropReporter


class Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', text))

    def debug(self, text):
        self.lines.append(('debug', text))


def test_drop_reporter_logs_the_first_ten_then_every_thousandth():
    logger = Logger()
    drops = DropReporter(logger)
    for i in range(2500):
        drops.drop('old', f'old {i}')
    drops.drop('future', 'future 0', level='debug')
    assert [text for _, text in logger.lines[:10]] == [f'old {i}' for i in range(10)]
    assert logger.lines[10:] == [('warning', 'old 999 (1000 old messages dropped so far)'),
                                 ('warning', 'old 1999 (2000 old messages dropped so far)'),
                                 ('debug', 'future 0')]
    assert drops.total == 2501 and drops.counts == {'old': 2500, 'future': 1}


def test_each_kind_has_its_own_count_and_the_limits_are_settable():
    logger = Logger()
    drops = DropReporter(logger, first=1, every=3)
    for i in range(6):
        drops.drop('a', f'a {i}')
        drops.drop('b', f'b {i}', level='debug')
    assert logger.lines == [('warning', 'a 0'), ('debug', 'b 0'),
                            ('warning', 'a 2 (3 a messages dropped so far)'),
                            ('debug', 'b 2 (3 b messages dropped so far)'),
                            ('warning', 'a 5 (6 a messages dropped so far)'),
                            ('debug', 'b 5 (6 b messages dropped so far)')]
    assert drops.counts == {'a': 6, 'b': 6} and drops.total == 12


def test_nothing_dropped_is_a_total_of_zero():
    assert DropReporter(Logger()).total == 0


def test_still_importable_from_the_node_runner():
    from qg_common import node_runner
    assert node_runner.DropReporter is DropReporter
