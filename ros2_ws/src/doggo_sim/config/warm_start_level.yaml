# The earlier route, not the bundled file's: LEVEL's transitions in the replay buffer and
# behaviour cloning of the actor before SAC (the warm start), then SAC. The bundled file is SAC
# from scratch (scratch_rig.yaml and its stages, then distill: docs/training.md). Every key is
# written out: these values are also the defaults of doggo_sim.learning.train_config.TrainConfig,
# except that a config without `demonstrations:` has none (a test keeps the two equal). Every
# key at every level is checked when a config is loaded: a misspelt one stops `train` (exit 2).
seed: 0
total_steps: 45000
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
  # Leg swing off the stand pose (rad^2, summed over the legs): levelling needs only the legs'
  # lengths; without this term SAC's policies swing them, shuffle their feet and walk off the
  # bench in about two minutes (4 mm/s; docs/experiments/imu-mount-and-swing.md).
  swing_weight: 20.0
  max_drift_m: 0.3
  curriculum: true
sac:
  learning_rate: 0.0003
  actor_lr_scale: 0.1
  batch_size: 256
  # 0.8, not 0.99: with 0.99 the critic's action gradient drives the warm-started actor into a
  # saturated posture within a few thousand updates (docs/experiments/discount-and-collapse.md); 0.8 degrades it far less.
  gamma: 0.8
  learning_starts: 500
  ent_coef: auto_0.005
  target_entropy: auto
  net_arch: [256, 256]
# Domain randomisation for the real robot (ranges centred on the rig-facing model, see
# docs/actuator.md): trunk mass 3-5 kg, foot friction 0.6-1.1, motor strength (real / configured
# torque constant) 0.85-1.15, rubber foot stiffness x0.6-1.5, observation latency 0-3 control
# periods, IMU mount error +-0.5 deg (the residual after `level_imu`; +-2 deg, an unlevelled
# chip, is an offset no policy can see, and with it SAC's updates only lowered eta_PF).
randomization:
  enabled: true
  latency_steps: [0, 3]
  imu_mount_error_deg: 0.5
  # Observed joint velocity and torque factors 0.5-2 (Fig. 10's e_v, e_t: a wrong encoder scale
  # or torque constant); without them SAC's file scored 8.9 % with the torques doubled.
  velocity_scale: [0.5, 2.0]
  torque_scale: [0.5, 2.0]
# Amplitude 0.3-1.0 x of the calibrated stroke and epsilon within +-50 deg of 90 deg (40-140 deg,
# so the demonstrations cover the 45 and 120 deg conditions of Table 1); delta stays at 100 deg/s.
# promote_eta: the episode eta_PF [%] that raises the level (with no fall; 0: the robot tilted less
# than the bench).
curriculum:
  start_level: 0.5
  promote_eta: 0.0
  amp_max: 1.0
  delta_spread: 0.0
  epsilon_spread_deg: 50.0
# best_policy.pt: the fall-free evaluation with the best worst-case eta_PF over the training
# condition and the weakest corners of Table 1 (one 10 s episode each).
eval:
  every_steps: 1500
  episodes: 2
  seconds: 10.0
  selection_conditions: [[50.0, 45.0], [200.0, 45.0], [200.0, 120.0], [200.0, 90.0]]
  selection_seconds: 10.0
  # Rows whose robot walked faster than 3 mm/s on the platform in any episode are not eligible.
  max_drift_mm_s: 3.0
  keep_policies: true
demonstrations:
  controller: level
  steps: 20000
  action_noise: 0.3
  bc_steps: 3000
  critic_warmup_steps: 5000
  # LEVEL gains robust to 0-3 periods of sensing-to-actuation latency (the emulated rig has
  # 2-3): kp 0.25, ki 8 keeps eta_PF at 76 % at every delay 0-3 (bench/tune_level.py); the
  # latency-free optimum (4, 16) falls with one period.
  level_gains: {kp: 0.25, ki: 8.0}
