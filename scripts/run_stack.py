#!/usr/bin/env python3
"""The paper's evaluation of Section V, end to end, as a ROS 2 node graph.

    python scripts/run_stack.py [--cycles N] [--scenario FILE] [--out DIR] [--realtime]
                                [--keep-running] [--json PATH]

(a) without compensation, (b) conventional, the tuner on the bag of (b), (c) proposed with
the tuned step applied live; a table, figures, and with --json a summary. Results in
runs/<timestamp> by default. The code is ``qg_stack.run_stack`` (also ``ros2 run qg_stack
run_stack`` where ros2 exists).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

    from pathlib import Path

    from qg_stack.run_stack import console_main

    console_main(runs_dir=Path(qg_env.REPO) / 'runs')
