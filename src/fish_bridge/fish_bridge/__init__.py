"""Bridge from coil on-time commands to the robot's serial radio.

protocol (frames), link (send/ack/retry/watchdog state machine), serial_link (the state machine on
a pyserial port), emulator (the robot side, for tests and emulated runs) are ROS-free; bridge_node
and robot_emulator are the nodes. The wire protocol is documented in docs/protocol.md.
"""
