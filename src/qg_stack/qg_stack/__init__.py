"""The qg graph put together (the only package that knows both the simulator and the controller).

``closed_loop``: the plant and controller cores in one process, the reference run of the graph.
``processes``: nodes started as separate processes on a domain of their own, all ended.
``graph``: one run of the node graph (plant, controller, recorder), start to finish.
``run_scenario``: the scenario file of a run, written beside its results.
``cases``, ``monitor``, ``stack_report``, ``stack_figures``, ``run_stack``: run_stack's
cases (a) none, (b) conventional, the tuner, (c) proposed live; its table, JSON and figures.
``sweep``, ``sweep_report``, ``sweep_cli``: the robustness sweep over plant mismatches.
"""
