# Stage 5 of the bundled file: stage 4's run after 315,000 steps, trained on with
#   train --config config/scratch_rig_stage5_still.yaml --init-from RUN4 --run-dir RUN5
# The bundled file is this run's actor at its last step (total_steps). Changes against stage 4:
# - sac.learning_rate 1e-4 (was 3e-4): stage 4 at 3e-4 falls apart after 315,000 steps; at
#   1e-4 the eta_PF at 100/90 stays at 92.0-94.3 % over these 20,000 steps (it drifts down
#   after 355,000: 90.2 % at 375,000);
# - env.slip_weight 3.0 (was 2.0) and env.ramp_slip_weight 1.0 (was 0: ramp episodes were not
#   charged for slip): stage 4's file walks its feet 5.5-7.0 cm in 120 s at 200/120 (delays
#   1-3) and 50/90 (delay 3), and creeps downhill on the 1 deg/s ramp before it slides off.
#   Lr 1e-4 with slip 2.0, or with slip 3.0 and 3.0 on the ramps too, gave files whose feet
#   walked further (docs/experiments.md, "Stage 5: a lower learning rate, the slip on ramps").
seed: 0
total_steps: 335000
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
  slip_weight: 3.0
  ramp_slip_weight: 1.0
  fall_penalty: 30.0
  ramp_episode_fraction: 0.7
  ramp_episode_rate_deg_s: [2.0, 5.0]
  curriculum: true
sac:
  learning_rate: 0.0001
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
