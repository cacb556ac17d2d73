#!/usr/bin/env python3
"""The kept-running graph for minutes, measured: ``run_stack.py --keep-running`` as a user runs it.

    python scripts/soak_keep_running.py [--minutes M] [--out DIR] [--json PATH]

Runs the main job with ``--keep-running`` on a ROS domain of its own, watches /tracking_error
and /plant/status for M minutes (default 10), ends it with Ctrl-C (SIGINT) and prints: the
real-time factor achieved, missed deadlines, alarms, every reversal's glitch and inverse
response against the in-process core's, the time Ctrl-C took and what was left running. The
code is ``qg_bench.soak``.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

    import argparse
    import json
    import time
    from pathlib import Path

    from qg_bench.soak import as_json, report, soak_keep_running
    from qg_stack.processes import fresh_domain_id

    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--minutes', type=float, default=10.0, help='how long to watch (default 10)')
    p.add_argument('--out', type=Path, default=None, help='default: runs/soak-<timestamp>')
    p.add_argument('--json', type=Path, default=None, help='write the figures as JSON here')
    args = p.parse_args()
    if not args.minutes > 0:
        p.error('--minutes must be above 0')
    out = (args.out or Path(qg_env.REPO) / 'runs' / time.strftime('soak-%Y%m%d-%H%M%S')).absolute()
    domain = int(os.environ['ROS_DOMAIN_ID']) if os.environ.get('ROS_DOMAIN_ID') else fresh_domain_id()
    print(f'load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; domain {domain}; {out}')
    result = soak_keep_running(Path(qg_env.REPO), out, args.minutes * 60.0, domain)
    print(report(result))
    print(f'load average {os.getloadavg()[0]:.2f} at the end')
    if args.json:
        args.json.write_text(json.dumps(as_json(result), indent=2) + '\n')
