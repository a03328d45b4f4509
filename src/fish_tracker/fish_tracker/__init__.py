"""Overhead-camera tracker publishing the robot's Odometry (docs/tracker.md).

ROS-free modules: camera_model, markers, detector, calibration, pose_filter, tracking, sources,
synthetic (the synthetic camera), image_conv (message types only). The ROS shell: tracker_node;
the commands calibrate_camera and render_camera.
"""
