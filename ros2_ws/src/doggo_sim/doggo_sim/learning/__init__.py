"""Learning: the Gymnasium env, the disturbance curriculum and the SAC trainer."""
