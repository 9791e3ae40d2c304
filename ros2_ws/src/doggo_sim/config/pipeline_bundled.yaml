# The chain that made the bundled policy file (ros2_ws/src/doggo_policy/policies/doggo_balance.pt),
# run by `ros2 run doggo_sim pipeline --out-dir DIR` (doggo_sim/learning/pipeline.py): five SAC
# stages, each `train --config CONFIG --init-from PREVIOUS --run-dir DIR/NAME`, then `distill` of
# the last stage's policy.pt. Config paths are relative to this file. Why each stage:
# docs/training.md, "The bundled file's record" and "The stage configs".
stages:
  - name: s1
    config: scratch_rig.yaml
    # scratch_rig.yaml's own total_steps (400,000, from scratch.yaml) is its from-scratch budget;
    # the chain stops it at 100,000 steps.
    total_steps: 100000
  - name: s2
    config: scratch_rig_stage2_feet.yaml
    init_from: s1
  - name: s3
    config: scratch_rig_stage3_ramps.yaml
    init_from: s2
  - name: s4
    config: scratch_rig_stage4_falls.yaml
    init_from: s3
  - name: s5
    config: scratch_rig_stage5_still.yaml
    init_from: s4
distill:
  name: s6
  from: s5
  # The actor at the end of stage 5 (335,000 steps).
  policy: policy.pt
  workers: 2
  # DistillSettings overrides (doggo_sim/learning/distill.py); none: the bundled file used the
  # defaults (rounds 3, updates 4000, seed 0, ...).
  settings: {}
# The file the pipeline writes into --out-dir, and where `--bundle` copies it (relative to this
# file; only at --steps-scale 1).
output: doggo_balance.pt
bundle: ../../doggo_policy/policies/doggo_balance.pt
