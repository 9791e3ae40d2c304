# Identity MPU9250 calibration (no correction); replace with the output of
# ros2 run doggo_hw calibrate_imu --output imu_calibration.yaml
version: 1
frame: sensor (MPU9250 accel/gyro axes, before mount_rpy)
accel_offset_m_s2: [0.0, 0.0, 0.0]
accel_scale: [1.0, 1.0, 1.0]
gyro_bias_rad_s: [0.0, 0.0, 0.0]
mag_hard_iron_t: [0.0, 0.0, 0.0]
mag_soft_iron: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
