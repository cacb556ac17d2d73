"""Benchmarks of the qg node graph (``scripts/bench.py``; ``qg_bench.cli`` is its main).

Sections: ``graph_sections`` (1 lockstep, 3 real time, 5 recorder: graph runs through
``qg_stack.graph``), ``inprocess`` (2: the cores, per-message costs), ``tuner_section`` (4);
their printouts ``report_*``. Machinery: ``runner`` (domains, groups, one graph run, the
ceiling), ``graph_metrics`` (a run's figures), ``watcher`` (memory and CPU of each process),
``probe`` (DDS stamps and counts), ``domains``, ``logs``, ``stats``, ``pyspy``, ``text``.
Run as modules: ``pingpong`` (the two-process ceiling), ``whatif`` (a node with a proposed
change applied at run time), ``plant_cost`` (the simulated stage's cost per step).
"""
