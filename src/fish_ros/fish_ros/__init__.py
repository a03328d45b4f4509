"""The ROS layer every node shares: ros_node (parameters, run), msg_conv (message <-> core), controller_node."""
