"""From the rig's recordings back to numbers and to the sim: read bags, analyze, replay, identify."""
