"""The qg graph put together (the only package that knows both the simulator and the controller).

``closed_loop``: the plant and controller cores in one process, the reference run of the graph.
``processes``: nodes started as separate processes on a domain of their own, all ended.
"""
