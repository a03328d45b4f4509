# Parameters of the lab graph (run_real.py): overhead camera -> tracker_node -> controller ->
# bridge_node -> radio -> robot. Units: SI (m, s, rad). Every parameter is documented in
# docs/interfaces.md. Edit the camera source, the calibration file and the serial port for your
# lab (or give run_real.py --camera / --calibration / --port). With --emulate, run_real.py points
# the same graph at the emulated robot (robot_emulator + camera_emulator) instead.
# Only what differs from a node's defaults is set: a commented line shows a parameter at its default
# (docs/interfaces.md lists them all); uncomment it to change it.
# Keys /**/NODE apply to the node NODE in any namespace (ros2 run ... --ros-args -r __ns:=/fish2).
/**/tracker_node:
  ros__parameters:
    source: camera:0               # camera:N or /dev/videoN, topic (image_raw), a video file, a folder
    # calibration_file: ''           # written by calibrate_camera (docs/tracker.md)
    # marker_id: 0
    # marker_size: 0.020
    # fps: 30.0
    # image_reliability: reliable    # source topic: reliable (camera_emulator); best_effort for a best-effort driver
    # lost_timeout: 0.3

/**/bridge_node:
  ros__parameters: {}         # every parameter at its default
    # port: /dev/ttyUSB0             # the radio dongle (better its /dev/serial/by-id/... link)
    # baudrate: 115200
    # ack_timeout: 0.05
    # max_retries: 3
    # watchdog_period: 2.0           # the robot gets STOP this long after its last step should have ended
    # watchdog_lead: 0.025

/**/path_publisher:
  ros__parameters: {}         # every parameter at its default
    # path_file: ''                  # empty: the paper's Bezier turn
    # spacing: 0.001

/**/gmpc_node:
  ros__parameters:
    # mode: fast                     # real time: the faithful solver takes seconds a step
    # lookahead: 0.05                # Table 2; docs/results.md shows 0.02 suits this robot better
    # cost: lookahead                # Algorithm 1; contouring needs no look-ahead matched to the robot
    # heading_weight: 0.0001
    # on_time_min: 0.2
    # on_time_max: 0.9
    # goal_tolerance: 0.025
    settle_time: 0.04              # radio + firmware delay before the coils start (emulated: 20-30 ms)
    # min_command_subscribers: 1     # hold until this many listen on fish/coil_cmd (bridge_node)

/**/ilc_node:
  ros__parameters:
    # model_file: ''                 # the shipped DAgger ILC
    # goal_tolerance: 0.025
    settle_time: 0.04
    # min_command_subscribers: 1

/**/recorder_node:                     # run_real.py records every run (--no-record: not)
  ros__parameters:
    # storage: mcap
    # not image_raw: 30 Hz camera frames would be ~27 MB/s; add it here to keep the video
    topics: [fish/odom, fish/path, fish/coil_cmd, fish/coil_sent, fish/reference, fish/plan,
             fish/ground_truth, /diagnostics]

# only with --emulate
/**/robot_emulator:
  ros__parameters:
    # plant: true                    # the reference plant swims the commands, in real time
    publish_odom: false            # the camera and tracker_node measure it
    truth_rate: 30.0               # true state for the emulated camera, at 30 Hz capture times
    # seed: 0

/**/camera_emulator:
  ros__parameters: {}         # every parameter at its default
    # seed: 0
    # occlusion_rate: 0.0            # no random hands; ~/occlude hides the robot on request
    # image_reliability: reliable    # as tracker_node subscribes
