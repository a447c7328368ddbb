"""Pure numerical core: numpy and scipy only, no ROS, no file I/O."""
