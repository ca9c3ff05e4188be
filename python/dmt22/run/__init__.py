"""The runtime: an exported model classifying a recording or a live stream.

- :mod:`dmt22.run.infer`: :class:`Classifier` (onnxruntime) over a recording or a stream.
- :mod:`dmt22.run.live`: ``dmt22 live``, packets from jAER UDP or DV TCP to decisions.
- :mod:`dmt22.run.decision`: the one decision message (``dmt22.decision/1``) and its encoder.
- :mod:`dmt22.run.sinks`: where decisions go, each sink behind a bounded queue and a thread;
  :mod:`dmt22.run.publish` (the ``--publish`` specs), :mod:`dmt22.run.mqtt` (MQTT) and
  :mod:`dmt22.run.ros2` (a ROS 2 MCAP recording).
- :mod:`dmt22.run.bench`: ``dmt22 bench``, the speed of each stage on this machine.

Nothing here imports torch or the learning and reporting code of :mod:`dmt22.learn`.
"""
