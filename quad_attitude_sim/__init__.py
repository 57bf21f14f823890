"""Quadrotor attitude dynamics: Euler's equations with RK4, and a ROS 2 node around them."""
