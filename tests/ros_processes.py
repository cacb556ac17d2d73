"""Moved to scripts/qg_processes.py (shared with run_stack); kept while imports move."""
from qg_processes import *  # noqa: F401,F403
from qg_processes import ProcessGroup, NodeProcess, ros_params, wait_until, fresh_domain_id, ros_env  # noqa: F401
