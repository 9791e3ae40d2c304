"""Physics: the PyBullet robot model, the actuator (ODrive cascade) model and the bench world."""
