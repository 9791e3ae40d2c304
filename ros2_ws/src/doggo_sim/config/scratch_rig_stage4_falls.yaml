# Stage 4 of the bundled file: stage 3's run after 240,000 steps, trained on with
#   train --config config/scratch_rig_stage4_falls.yaml --init-from RUN3 --run-dir RUN4
# Only what changes against its parent; why each value: docs/training.md, "The stage configs".
extends: scratch_rig_stage3_ramps.yaml
total_steps: 315000
env:
  slip_weight: 2.0
  fall_penalty: 30.0
  ramp_episode_fraction: 0.7
