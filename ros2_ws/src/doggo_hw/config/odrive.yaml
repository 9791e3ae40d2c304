# ODrive V3.5 bridge configuration for doggo_hw odrive_node (firmware 0.5.x, odrive==0.5.4).
#
# One board per leg in Doggo's order: leg0 front_left, leg1 back_left, leg2 back_right,
# leg3 front_right; per board axis0 = alpha, axis1 = beta (swap here if your wiring differs).
#
# !!! PLACEHOLDER SERIALS !!!  The serials below (FFFF0000000x) are NOT real boards.
# Replace each with the board's serial as odrivetool prints it (hex, e.g. "2087377E3548";
# in odrivetool: format(odrv0.serial_number, 'X')), quote it, and set
# serials_are_placeholders: false.  Directions (+1/-1) must also be checked on the robot:
# a positive joint command must move the link about the trunk's -y axis (contract.py).
#
# Per joint: serial, axis (0/1), direction (+1/-1),
#   zero_offset_turns: motor turns at joint zero (upper links horizontal, the power-on pose:
#                      0 with incremental encoders), gear_ratio (default contract.GEAR_RATIO).
odrive:
  serials_are_placeholders: true
  command_timeout_s: 0.1      # no /joint_commands for this long -> hold
  idle_after_s: 1.0           # then hold this long -> AXIS_STATE_IDLE
  watchdog_timeout_s: 0.25    # firmware watchdog: axis idles itself if the host stops feeding
  control_mode: 3             # CONTROL_MODE_POSITION_CONTROL (the only one supported)
  # input_mode (1 PASSTHROUGH or 3 POS_FILTER, which also gets input_filter_bandwidth) and
  # current_limit_a (motor.config.current_lim): default doggo_policy.actuator.ODRIVE's; set
  # them here only to override the controller settings the policy was trained with.
  cycle_rate_hz: 200.0        # per-board loop rate (0 = as fast as USB allows)
  discovery_timeout_s: 3.0    # one find_any attempt per board
  reconnect_period_s: 1.0     # pause between discovery attempts of a missing board
  arm_timeout_s: 1.0          # wait for CLOSED_LOOP_CONTROL after requesting it
  rearm_ramp_s: 1.0           # after a re-arm: ramp from the measured pose to the command
  error_check_period_s: 0.5   # full error scan of a connected board
  # calib_scan_distance_rad: encoder offset calibration run at start-up when the encoder is
  # not ready (after every power-up); default 4 pi rad electrical: each link turns up to 27 deg
  # either way (doggo_hw README, "Start-up calibration"), so the legs must hang free.
  # calib_range: the firmware's CPR / pole-pair check of that scan (encoder.cpp): default
  # 0.02 x 16 pi / calib_scan_distance_rad (0.08 at 4 pi), the slack the firmware allows at
  # its own 16 pi scan (odrive_config.calib_range_for; docs/hardware.md).
  hold_mode: last             # hold the last target ("last") or contract nominal ("nominal")
  safe_state: damped          # after holding, and at once when another board faults:
                              # "damped" (closed loop, velocity 0: no stiffness) or "idle"
  damped_current_limit_a: 10.0  # motor.config.current_lim while damped (<= current_limit_a)
  joints:
    front_left_alpha:  {serial: "FFFF00000000", axis: 0, direction: 1, zero_offset_turns: 0.0}
    front_left_beta:   {serial: "FFFF00000000", axis: 1, direction: 1, zero_offset_turns: 0.0}
    back_left_alpha:   {serial: "FFFF00000001", axis: 0, direction: 1, zero_offset_turns: 0.0}
    back_left_beta:    {serial: "FFFF00000001", axis: 1, direction: 1, zero_offset_turns: 0.0}
    back_right_alpha:  {serial: "FFFF00000002", axis: 0, direction: 1, zero_offset_turns: 0.0}
    back_right_beta:   {serial: "FFFF00000002", axis: 1, direction: 1, zero_offset_turns: 0.0}
    front_right_alpha: {serial: "FFFF00000003", axis: 0, direction: 1, zero_offset_turns: 0.0}
    front_right_beta:  {serial: "FFFF00000003", axis: 1, direction: 1, zero_offset_turns: 0.0}
