"""Layer 2, the adapters to the world: detectors (:mod:`~gazeintent.adapters.detection`), gaze
and video sources (:mod:`~gazeintent.adapters.sources`: Pupil Capture, Pupil recordings, Neon),
the ROS 2 message definitions (:mod:`~gazeintent.adapters.ros_messages`), the robot link and pick
executor (:mod:`~gazeintent.adapters.robot`), session bags (:mod:`~gazeintent.adapters.recording`)
and annotated video (:mod:`~gazeintent.adapters.annotate`).

Adapters use :mod:`gazeintent.method` and never :mod:`gazeintent.apps`.
"""
