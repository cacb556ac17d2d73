"""How big each section of the bench is: the full run, and ``--quick`` (a test of the bench).

``--quick`` runs every section, with every key of the JSON, at a size that takes about a minute
on two cores: it shows that each section works and each figure is a number, not what the figure
is (a 1 s lockstep run is mostly its start).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

__all__ = ['BenchSizes', 'FULL', 'QUICK']


@dataclass(frozen=True)
class BenchSizes:
    """The sizes of one bench run."""

    # The command line's durations [s] when not given (argparse destinations).
    durations: Dict[str, float] = field(default_factory=dict)
    round_trips: int = 5000                    # the bare round trip's count (the ceiling)
    tuner_bag_seconds: Tuple[int, ...] = (1, 10, 60)   # the tuner's bags [s of recording]
    main_job_args: Tuple[str, ...] = ()        # run_stack.py's extra options
    circle_args: Tuple[str, ...] = ()          # circle_test.py --graph --quick's extra options
    sweep_cases: Optional[int] = None          # the first N cases of the quick sweep (None: all)
    quiet_listen_s: float = 1.0                # how long a new domain is watched for strangers


FULL = BenchSizes(durations={'seconds': 10.0, 'rt_seconds': 60.0, 'rt_tricks_seconds': 20.0,
                             'recorder_seconds': 60.0})
QUICK = BenchSizes(
    durations={'seconds': 1.0, 'rt_seconds': 2.0, 'rt_tricks_seconds': 0.5,
               'recorder_seconds': 1.0},
    round_trips=300, tuner_bag_seconds=(1, 2, 3), main_job_args=('--cycles', '1'),
    circle_args=('--feeds', '3000', '--radius-mm', '8'), sweep_cases=2, quiet_listen_s=0.3)
