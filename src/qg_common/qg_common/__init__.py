"""What every qg node shares (no simulator, no controller).

Pure modules (no rclpy): ``errors`` (the base of every error reported as one line),
``scenario`` (the scenario schema; the scenario files are package data, also in share/),
``topics`` (the graph's topic names), ``drop_reporter`` (dropped messages counted, logged
sparsely). ROS-facing: ``qos``, ``stamps``, ``node_runner``
(the main() of every node), ``parameters`` (parameters declared from one table).
"""
