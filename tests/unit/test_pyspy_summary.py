"""qg_bench.pyspy: a py-spy raw profile is split into the categories the bench reports."""

from qg_bench.pyspy import PROFILE_CATEGORIES, summarize_pyspy


def test_each_stack_lands_in_its_category_and_the_shares_sum_to_one(tmp_path):
    raw = tmp_path / 'profile.txt'
    raw.write_text('\n'.join([
        'main (m.py:1);PlantNode._run_lockstep (qg_plant_sim/node.py:424) 30',
        'main (m.py:1);PlantNode._advance (n.py:2);Publisher.publish (rclpy/publisher.py:72) 50',
        'main (m.py:1);RecordingSession.take_waiting (s.py:1);PolledReaders.take (r.py:302) 8',
        'main (m.py:1);RecordingSession.write (s.py:2);BagRecorder.write (b.py:1);x (w.py:3) 7',
        'main (m.py:1);Controller.update (law.py:9) 5',
        'not a stack line',
    ]) + '\n')
    summary = summarize_pyspy(str(raw))
    shares = summary['categories']
    assert summary['samples'] == 100
    assert shares[PROFILE_CATEGORIES[0]] == 0.05          # core update
    assert shares[PROFILE_CATEGORIES[1]] == 0.50          # publish
    assert shares[PROFILE_CATEGORIES[3]] == 0.30          # the executor's wait, under the loop
    assert shares[PROFILE_CATEGORIES[4]] == 0.08          # the recorder's takes
    assert shares[PROFILE_CATEGORIES[5]] == 0.07          # the bag
    assert abs(sum(shares.values()) - 1.0) < 1e-12
    assert summary['top_leaves'][0] == ('Publisher.publish (rclpy/publisher.py:72)', 0.5)


def test_a_missing_or_empty_profile_is_none(tmp_path):
    assert summarize_pyspy(str(tmp_path / 'absent.txt')) is None
    (tmp_path / 'empty.txt').write_text('')
    assert summarize_pyspy(str(tmp_path / 'empty.txt')) is None
