# imu_node parameters (doggo_hw.imu_node; documented in its module docstring).
# Use: ros2 run doggo_hw imu_node --ros-args --params-file config/imu_node.yaml
imu_node:
  ros__parameters:
    bus: 1                    # /dev/i2c-1 on the Raspberry Pi
    address: 104              # 0x68 (105 = 0x69 with AD0 high)
    rate_hz: 200.0            # timer rate; also sets SMPLRT_DIV = 1000 / rate - 1
    frame_id: imu_link        # contract.IMU_FRAME_ID
    mount_rpy: [0.0, 0.0, 0.0]  # chip rotation in imu_link [rad], readings are rotated by it
    use_mag: false            # balance needs no yaw; motors disturb the magnetometer
    calibration_file: ""      # YAML from `ros2 run doggo_hw calibrate_imu`
    gyro_range_dps: 2000      # 250, 500, 1000, 2000
    accel_range_g: 8          # 2, 4, 8, 16
    bias_samples: 200         # gyro bias averaged at start while still (0 = from calibration)
    bias_after: ""            # Bool topic that must be true first (rig.launch.xml: /odrive_node/ready)
    filter_gain: 0.5
    retry_period_s: 1.0
    diagnostics_period_s: 1.0
    orientation_stddev: 0.02            # rad (roll, pitch)
    angular_velocity_stddev: 0.005      # rad/s
    linear_acceleration_stddev: 0.05    # m/s^2
    magnetic_field_stddev: 1.0e-6       # T
    emulate: ""               # "still", "tilted", "sway", "tumble", "missing": emulated bus
