# Parameters of the radio bridge and of the robot emulator (fish_bridge). Units: SI (s).
# Every parameter is documented in docs/interfaces.md; the wire protocol in
# src/fish_bridge/docs/protocol.md. In the lab only bridge_node runs, with `port` the dongle
# (better its stable /dev/serial/by-id/... link); robot_emulator stands in for radio + robot.
# Only what differs from a node's defaults is set: a commented line shows a parameter at its default
# (docs/interfaces.md lists them all); uncomment it to change it.
# Keys /**/NODE apply to the node NODE in any namespace (ros2 run ... --ros-args -r __ns:=/fish2).
/**/bridge_node:
  ros__parameters: {}         # every parameter at its default
    # port: /dev/ttyUSB0         # any pyserial URL: a device or pty path, loop://, socket://HOST:PORT
    # baudrate: 115200
    # dry_run: false             # true: no port, commands are validated, logged and reported as dry_run
    # ack_timeout: 0.05          # per attempt
    # max_retries: 3             # attempts after the first; then the command is reported failed
    # watchdog_period: 2.0       # stop this long after the last step sent should have ended (b + d after it)
    # watchdog_lead: 0.025       # the stop leaves this early, so it arrives within watchdog_period
    # reconnect_period: 0.5
    # on_time_min: 0.0
    # on_time_max: 1.5           # the firmware's limit
    # clamp_to_range: false      # false: out-of-range commands are rejected, never forwarded
    # diagnostics_period: 1.0

/**/robot_emulator:
  ros__parameters: {}         # every parameter at its default
    # link_path: /tmp/fish_robot # give bridge_node port: /tmp/fish_robot to talk to the emulator
    # max_on_time: 1.5
    # drop_rate: 0.0
    # corrupt_rate: 0.0
    # delay_rate: 0.0
    # delay_min: 0.0
    # delay_max: 0.0
    # fault_seed: 0
    # plant: true                # run commands on the reference plant and publish fish/odom
    # seed: 0
    # initial_pose: [0.10, 0.45, 0.0]
    # initial_twist: [0.0, 0.0, 0.0]
    # idle_publish_period: 1.0
    # min_subscribers: 1
