"""Control: the attitude controller and the offline closed loop, free of ROS."""
