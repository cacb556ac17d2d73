#!/usr/bin/env python3
"""Run the whole test suite: sets up the environment by itself first (venv, wheels, colcon build).

Usage: python scripts/run_tests.py [pytest arguments]
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

qg_env.ensure()

import pytest  # noqa: E402  (only inside the environment)

args = sys.argv[1:] or [os.path.join(qg_env.REPO, 'tests')]
sys.exit(pytest.main(['-p', 'no:cacheprovider', '-ra'] + args))
