"""ROS-free core: units, frames, path and GetRef, the FDM and its trainer, metrics, plots."""
