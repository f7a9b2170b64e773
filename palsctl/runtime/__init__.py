"""The daemon: the control node's cycle, the fixed-rate loop, sd_notify."""
