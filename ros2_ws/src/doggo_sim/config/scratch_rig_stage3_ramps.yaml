# Stage 3 of the bundled file: stage 2's run after 125,000 steps, trained on with
#   train --config config/scratch_rig_stage3_ramps.yaml --init-from RUN2 --run-dir RUN3
# Only what changes against its parent; why each value: docs/training.md, "The stage configs".
extends: scratch_rig_stage2_feet.yaml
total_steps: 240000
env:
  ramp_episode_fraction: 0.4
  ramp_episode_rate_deg_s: [2.0, 5.0]
