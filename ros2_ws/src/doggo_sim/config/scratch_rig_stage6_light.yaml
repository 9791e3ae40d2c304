# Stage 6 (a candidate, not yet the bundled file's): stage 5's run trained on with the trunk
# mass drawn down to 2.5 kg and the observed velocity scale up to 3, where the bundled file
# loses to LEVEL (3 kg, Fig. 10's e_v = 2) or falls (e_v 2.8), and selected on the light trunk:
#   train --config config/scratch_rig_stage6_light.yaml --init-from RUN5 --run-dir RUN6
# Only what changes against its parent; why each value: docs/training.md, "The stage configs".
extends: scratch_rig_stage5_still.yaml
total_steps: 365000
randomization:
  trunk_mass_kg: [2.5, 5.0]
  velocity_scale: [0.5, 3.0]
eval:
  selection_trunk_mass: [[100.0, 45.0, 3.0], [200.0, 45.0, 3.0]]
