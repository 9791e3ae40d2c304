# Stage 4 of the bundled file: stage 3's run after 240,000 steps, trained on with
#   train --config config/scratch_rig_stage4_still.yaml --init-from RUN3 --run-dir RUN4
# to 325,000 steps; stage 5 (scratch_rig_stage5_falls.yaml) goes on from there. The previous
# bundled file was this run's actor at 300,000 steps. Changes against stage 3:
# - env.slip_weight 2.0 (was 0.5): stage 3's file kept its trunk level but its feet moved about
#   10 cm in 120 s at 200/90; charging the slip 4x harder brings that to 2.4 cm (at most 6.4 cm
#   over the 18 conditions);
# - env.ramp_episode_fraction 0.7 (was 0.4), and ramp episodes no longer charge the slip: with
#   the slip charged on ramps too, the file of step 300,000 fell off the ramps at 28.8 / 29.3 deg
#   of bench tilt (1 / 5 deg/s) instead of 35.6 / 38.9 deg.
seed: 0
total_steps: 325000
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
