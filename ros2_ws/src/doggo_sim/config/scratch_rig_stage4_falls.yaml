# Stage 4 of the bundled file: stage 3's run after 240,000 steps, trained on with
#   train --config config/scratch_rig_stage4_falls.yaml --init-from RUN3 --run-dir RUN4
# Stage 5 goes on from this run's checkpoint at its last step (total_steps). Changes against
# stage 3:
# - env.slip_weight 2.0 (was 0.5): stage 3's files keep the trunk level but their feet walk
#   (about 10 cm in 120 s at 200/90 with phi 0.35); charging the slip 4x harder holds them;
# - env.ramp_episode_fraction 0.7 (was 0.4), and ramp episodes do not charge the slip: with the
#   slip charged on ramps too, files fell off the ramps at 28.8 / 29.3 deg of bench tilt;
# - env.fall_penalty 30: charged once when an episode ends by a fall or off the platform. With
#   tilt weight 10 every step's reward is negative beyond 5.7 deg of robot tilt, so without it a
#   fall paid and the files tipped themselves off the ramps early. --init-from re-rewards the
#   buffer's falls by -30. A penalty of 100 (the worst-case bound, 73.5, rounded up) gave files
#   whose feet walked further in 120 s (docs/experiments.md, "A fall penalty for the ramps");
# - total_steps: with phi 0.5 rad (contract 1.1.0) this stage falls apart 45,000-100,000 steps
#   in (eta_PF at 100/90, seed 0: 93.5 % at 315,000, 87.5 % at 330,000, 12.1 % at 340,000;
#   seed 1: 92.0 % at 280,000, -0.2 % at 305,000), so it stops at 315,000.
#   Up to contract 1.0.0 these settings were two stages (slip and ramps, then the fall
#   penalty); with phi 0.5 the first of them fell apart the same way before the penalty came.
seed: 0
total_steps: 315000
env:
  delta_deg_s: 100.0
  epsilon_deg: 90.0
  disturbance: sine
  episode_seconds: 10.0
  obs_noise: 0.05
  action_noise: 0.05
  reward_k: 0.01
  tilt_weight: 10.0
  action_rate_weight: 0.1
  drift_weight: 2.0
  swing_weight: 20.0
  max_drift_m: 0.3
  slip_weight: 2.0
  fall_penalty: 30.0
  ramp_episode_fraction: 0.7
  ramp_episode_rate_deg_s: [2.0, 5.0]
  curriculum: true
sac:
  learning_rate: 0.0003
  actor_lr_scale: 1.0
  batch_size: 256
  gamma: 0.8
  learning_starts: 1000
  ent_coef: auto
  net_arch: [256, 256]
  # One update every two env steps: 2.2x the env steps per second of one per step with SB3
  # here (bench/bench_learner_speed.py).
  train_freq: 2
  gradient_steps: 1
  privileged_critic: true
randomization:
  enabled: true
  latency_steps: [0, 3]
  imu_mount_error_deg: 0.5
  velocity_scale: [0.5, 2.0]
  torque_scale: [0.5, 2.0]
# Level 0: 0.3 x the calibrated stroke at the training condition; each level adds stroke (up to
# 1.0 x) and epsilon spread (up to +-50 deg). Up by 0.1 after an episode with no fall and
# eta_PF >= 50 %, down by 0.2 after a fall.
curriculum:
  start_level: 1.0
  promote_eta: 50.0
  amp_max: 1.0
  delta_spread: 0.0
  epsilon_spread_deg: 50.0
eval:
  every_steps: 5000
  episodes: 1
  seconds: 10.0
  selection_conditions: [[50.0, 45.0], [50.0, 120.0], [200.0, 90.0]]
  selection_latency_steps: [3]
  keep_policies: true
demonstrations:
  controller: null
