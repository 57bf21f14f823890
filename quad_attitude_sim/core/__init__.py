"""ROS-free core: the physics, the integrator, parameters, the stepper and profiles."""
