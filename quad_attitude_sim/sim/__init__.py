"""The simulation around the physics: parameters, the stepper, batches, sensors, profiles."""
