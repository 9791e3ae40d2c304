# SAC from scratch on the nominal robot: no demonstrations, no warm start, no randomisation;
# the paper's 5 % observation / action noise and an automatic disturbance curriculum that
# promotes on success and demotes on a fall.  Not the paper's reward alone: Eq. 2 (reward_k)
# plus tilt, action-rate, drift and swing shaping terms (weights below).  Its measured curves:
# docs/training.md, "SAC from scratch: scratch.yaml and scratch_rig.yaml".
seed: 0
total_steps: 400000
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
randomization:
  enabled: false
# Level 0: 0.3 x the calibrated stroke at the training condition; each level adds stroke (up to
# 1.0 x) and epsilon spread (up to +-50 deg). Up by 0.1 after an episode with no fall and
# eta_PF >= 50 %, down by 0.2 after a fall.
curriculum:
  start_level: 0.0
  promote_eta: 50.0
  amp_max: 1.0
  delta_spread: 0.0
  epsilon_spread_deg: 50.0
eval:
  every_steps: 5000
  episodes: 1
  seconds: 10.0
  selection_conditions: []
  keep_policies: false
demonstrations:
  controller: null
