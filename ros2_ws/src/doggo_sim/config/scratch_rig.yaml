# SAC from scratch with the rig's randomisation: scratch.yaml (no demonstrations, no warm start,
# the automatic curriculum) plus the training randomisation (observation delay 0-3 periods, IMU
# mount error, observed velocity / torque scales; trunk mass, friction, motor strength and foot
# stiffness within their ranges, docs/actuator.md) and an asymmetric critic (the critics also
# see the undelayed measurement and the episode's randomised parameters; the actor does not).
# The first stage of the bundled file, and what `train` runs without --config.
extends: scratch.yaml
sac:
  privileged_critic: true
randomization:
  enabled: true
  latency_steps: [0, 3]
  imu_mount_error_deg: 0.5
  velocity_scale: [0.5, 2.0]
  torque_scale: [0.5, 2.0]
