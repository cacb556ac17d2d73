"""The guide "Recording and re-tuning from a bag by hand" (docs/guides/recording.md), its block run
exactly as printed."""

from __future__ import annotations

import re

import pytest

pytest.importorskip('rclpy')

from readme import run_in_repository, shell_blocks  # noqa: E402

pytestmark = pytest.mark.integration

PAGE = 'docs/guides/recording.md'
SECTION = '# Recording and re-tuning from a bag by hand'


def test_the_guides_recipe_records_tunes_and_applies_the_step_live(tmp_path):
    code, out = run_in_repository(shell_blocks(PAGE, SECTION)[0], tmp_path, timeout_s=400)
    assert code == 0, out
    assert 'Traceback' not in out
    assert (tmp_path / 'my_bag' / 'metadata.yaml').is_file(), out
    assert (tmp_path / 'step_injection.yaml').is_file(), out
    assert re.search(r'published on \S*step_injection to [12] subscriber', out), out
    assert 'mode proposed' in out and re.search(r'step injection from \S*my_bag applied', out), out
    assert out.count('stopping after 2000 steps') == 2, out
