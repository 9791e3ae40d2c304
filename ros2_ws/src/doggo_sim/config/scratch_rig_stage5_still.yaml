# Stage 5 of the bundled file: stage 4's run after 315,000 steps, trained on with
#   train --config config/scratch_rig_stage5_still.yaml --init-from RUN4 --run-dir RUN5
# The bundled file is this run's actor at its last step, then distilled (docs/training.md).
# Only what changes against its parent; why each value: docs/training.md, "The stage configs".
extends: scratch_rig_stage4_falls.yaml
total_steps: 335000
env:
  slip_weight: 3.0
  ramp_slip_weight: 1.0
sac:
  learning_rate: 0.0001
