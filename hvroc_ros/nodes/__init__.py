"""The session's ROS 2 nodes, one per module, each with ``main(args=None)`` for ``ros2 run``.

``mass_damper_sim``, ``sim_human``, ``hvroc_automation``, ``task_scheduler``, ``recorder``;
shared plumbing in ``_ros`` (topics, QoS, conversions, spinning) and ``_params`` (declaration).
The nodes only translate messages; their logic is in :mod:`hvroc_ros.session`.
"""
