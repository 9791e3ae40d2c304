# Fine-tuning a finished file for a lighter trunk: SAC on from the bundled policy file (its
# actor copied, its own transitions in the buffer, the critics warmed up on them with the actor
# held), with the trunk mass drawn from 2.5-5 kg instead of 3-5 kg: the bundled file loses to
# LEVEL below about 3.5 kg (docs/training.md, "Beyond the training ranges").
#   train --config config/finetune_light_trunk.yaml --run-dir RUN
# Everything else is stage 5's (the bundled file's last SAC stage).
extends: scratch_rig_stage5_still.yaml
total_steps: 40000
sac:
  # Slower than stage 5 (1.0; the LEVEL warm start: 0.1) and a small entropy bonus,
  # so that the first updates, against critics that have seen only the file's own actions, do
  # not undo the file.
  actor_lr_scale: 0.3
  ent_coef: auto_0.005
  learning_starts: 500
randomization:
  trunk_mass_kg: [2.5, 5.0]
demonstrations:
  controller: policy
  steps: 20000
  # The file's own actions with a little exploration around them (LEVEL's warm start: 0.3).
  action_noise: 0.1
  bc_steps: 0
  critic_warmup_steps: 5000
