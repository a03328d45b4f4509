# Parameters of tracker_node (fish_tracker). Units: SI (m, s, rad). Every parameter is documented in
# docs/interfaces.md; the calibration file format in docs/tracker.md.
# Only what differs from a node's defaults is set: a commented line shows a parameter at its default
# (docs/interfaces.md lists them all); uncomment it to change it.
# Keys /**/NODE apply to the node NODE in any namespace (ros2 run ... --ros-args -r __ns:=/fish2).
/**/tracker_node:
  ros__parameters: {}         # every parameter at its default
    # source: topic                  # topic (image_raw), camera:N or /dev/videoN, a video file, or a folder
    # calibration_file: ''           # required: written by calibrate_camera
    # marker_id: 0                   # the robot's ArUco marker
    # dictionary: DICT_4X4_50
    # marker_size: 0.020             # m, side of the black square
    # fps: 30.0                      # folder frame rate; requested from a camera
    # playback_rate: 1.0             # files/folders: 1 = real time, 0 = as fast as processed
    # stamp_origin: -1.0             # files/folders: stamp = origin + time in the file; < 0: node clock at start
    # min_subscribers: 0             # files/folders: wait for this many fish/odom subscribers
    # exit_at_end: true
    # camera_latency: 0.0            # s, cameras: exposure-to-grab delay
    # lost_timeout: 0.3              # s without a detection -> lost (WARN on /diagnostics)
    # position_noise: 0.00005        # m, per-frame measurement noise
    # heading_noise: 0.003           # rad
    # acceleration_noise: 0.0001     # m^2/s^3, filter process noise
    # yaw_acceleration_noise: 0.2    # rad^2/s^3
    # min_correlation: 0.8
    # template_blur: 0.7             # px
    # image_reliability: reliable    # QoS of image_raw: reliable (our cameras), best_effort for a best-effort driver
    # diagnostics_period: 1.0        # s
