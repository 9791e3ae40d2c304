"""Emulation: the rig's devices (ODrive, MPU9250, Due) at their lowest interface, driven by the sim."""
