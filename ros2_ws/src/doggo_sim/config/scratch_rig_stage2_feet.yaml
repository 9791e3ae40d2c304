# Stage 2 of the bundled file: scratch_rig.yaml's run after 100,000 steps, trained on with
#   train --config config/scratch_rig_stage2_feet.yaml --init-from RUN1 --run-dir RUN2
# Only what changes against its parent; why each value: docs/training.md, "The stage configs".
extends: scratch_rig.yaml
total_steps: 125000
env:
  slip_weight: 0.5
curriculum:
  start_level: 1.0
eval:
  selection_conditions: [[50.0, 45.0], [50.0, 120.0], [200.0, 90.0]]
  selection_latency_steps: [3]
  keep_policies: true
