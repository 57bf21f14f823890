"""The physics: Euler's equations, the quaternion and the RK4 step, free of ROS."""
