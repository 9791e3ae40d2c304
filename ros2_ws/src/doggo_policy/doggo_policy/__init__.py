"""Doggo balance policy: the robot contract, policy files and the balance node."""
