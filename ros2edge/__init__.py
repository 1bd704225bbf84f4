"""The ROS 2 edge: everything that speaks ROS 2 over DDS at run time.

- :mod:`ros2edge.serve`: ``python -m twin serve`` (the twin as a ROS 2 robot),
- :mod:`ros2edge.ros2_io`: ``Ros2IO``, nav's I/O layer over DDS,
- :mod:`ros2edge.wallclock`: the 10 Hz loop in wall-clock time (``nav run --robot ros2``),
- :mod:`ros2edge.navrun`: that robot backend as ``nav`` finds it (:mod:`nav.robots`),
- :mod:`ros2edge.bench`: ``make bench``'s DDS section.

It sits above ``nav`` and ``twin`` (docs/architecture.md), which reach it only through entry
points (pyproject.toml: ``trailer_twin.commands``, ``trailer_twin.robots``); the wire itself
(messages, CDR, MCAP, the DDS node) is :mod:`ros2wire`, below them.
"""
