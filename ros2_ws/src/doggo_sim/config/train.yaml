# Default SAC training config of the bundled policy (see README "Training").
seed: 0
total_steps: 150000
env:
  delta_deg_s: 100.0
  epsilon_deg: 90.0
  disturbance: sine
  episode_seconds: 10.0
  obs_noise: 0.05
  action_noise: 0.05
  reward_k: 0.01
  tilt_weight: 3.0
  action_rate_weight: 0.02
  drift_weight: 2.0
  curriculum: true
sac:
  learning_rate: 0.0003
  batch_size: 256
  gamma: 0.98
  learning_starts: 500
  ent_coef: auto_0.1
  net_arch: [256, 256]
eval:
  every_steps: 10000
  episodes: 2
  seconds: 10.0
