"""The project's ROS messages without ROS: topic and type names, and a numpy CDR codec.

ROS-free (numpy only; never rclpy, rosbags or mcap), so the live node (:mod:`npts_ros.node`)
and the bag tools (:mod:`npts_ros.bag`) share one codec and one set of names:
:mod:`npts_ros.msgs.topics` names the topics, message types and frame ids,
:mod:`npts_ros.msgs.cdr` encodes and decodes the fixed-layout messages in whole arrays.
"""
