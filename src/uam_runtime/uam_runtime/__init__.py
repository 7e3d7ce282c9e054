"""uam_runtime: what the UAM SIL nodes share on top of rclpy.

Modules without rclpy (importable by offline tools): ``topics`` (the topic table and message
contents), ``cdr`` and ``wire`` (the per-tick messages as CDR bytes), ``ticks`` (the tick
grid and :class:`~uam_runtime.ticks.TickSync`). With rclpy: ``interfaces`` (node names,
inputs, outputs, QoS), ``parameters`` (declaration from uam_core's schema), ``executor``,
``process`` (the entry point of every node executable), ``composition`` (in-process
delivery between nodes of one process), ``container`` (the ``uam_container`` executable) and
``controller`` (what the two controller nodes share).
"""
