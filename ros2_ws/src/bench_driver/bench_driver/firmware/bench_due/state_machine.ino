/* state_machine.ino (tab of bench_due): the control step: e-stop, limit switches, homing,
 * the comm watchdog and the stall recovery. */

/* ------------------------------------------------------------------------------------------
 * Control step (1 kHz)
 * ---------------------------------------------------------------------------------------- */
/* Sample the limit switches once per control step: a switch counts as triggered after
 * SWITCH_DEBOUNCE_SAMPLES consecutive triggered reads (bounce and EMI glitches shorter than
 * BENCH_SWITCH_DEBOUNCE_MS are ignored); the step count at the first triggered read after a
 * debounced release marks the contact (the bounce that follows does not move it). */
static void sampleSwitches() {
  for (uint8_t k = 0; k < 3; ++k) {
    if (digitalRead(kLowPins[k]) != SWITCH_TRIGGERED) {
      sw_low_n[k] = 0;
      if (sw_low_off[k] < SWITCH_DEBOUNCE_SAMPLES) ++sw_low_off[k];
    } else {
      if (sw_low_off[k] >= SWITCH_DEBOUNCE_SAMPLES) { /* first contact after a release */
        noInterrupts();
        sw_low_mark[k] = step_count[k];
        interrupts();
      }
      sw_low_off[k] = 0;
      if (sw_low_n[k] < SWITCH_DEBOUNCE_SAMPLES) ++sw_low_n[k];
    }
    if (digitalRead(kHighPins[k]) != SWITCH_TRIGGERED) sw_high_n[k] = 0;
    else if (sw_high_n[k] < SWITCH_DEBOUNCE_SAMPLES) ++sw_high_n[k];
  }
}
static bool lowSwitch(uint8_t k) { return sw_low_n[k] >= SWITCH_DEBOUNCE_SAMPLES; }
static bool highSwitch(uint8_t k) { return sw_high_n[k] >= SWITCH_DEBOUNCE_SAMPLES; }

/* True while the e-stop input reads pressed, debounced (loop context). */
static bool estopPressed() {
  noInterrupts();
  bool held = estopHeld();
  interrupts();
  return held;
}

/* True while the e-stop input reads released, debounced (loop context). */
static bool estopReleased() {
  noInterrupts();
  bool held = estopReleasedHeld();
  interrupts();
  return held;
}

/* Stop every axis where it is and latch a homing fault (plus ``extra`` fault bits). */
static void failHoming(uint16_t extra) {
  faults |= BENCH_FAULT_HOMING_FAILED | extra;
  state = BENCH_STATE_FAULT;
  for (uint8_t k = 0; k < 3; ++k) {
    axes[k].vel = 0.0f;
    setStepVelocity(k, 0.0f);
  }
}

/* An upper switch may read triggered during homing only while the axis moves down off it
 * (the first HOME_BACKOFF_M of the fast seek); anywhere else it is a stuck or broken switch. */
static bool upperSwitchFault(uint8_t k, const Axis &a) {
  if (!highSwitch(k)) return false;
  return a.homing != HP_SEEK_FAST || a.homing_mark - measuredStroke(k) > HOME_BACKOFF_M;
}

/* One homing phase of axis k; returns a fault bit to latch (0: none). */
static uint16_t homingPhase(uint8_t k, Axis &a, float dt) {
  switch (a.homing) {
    case HP_SEEK_FAST: /* down fast until the lower switch, within the full travel */
      integrate(a, -BENCH_HOMING_FAST_M_S, BENCH_A_MAX_M_S2, dt);
      if (lowSwitch(k)) {
        a.homing = HP_BACKOFF;
        a.homing_mark = measuredStroke(k);
        a.vel = 0.0f;
      } else if (a.homing_mark - measuredStroke(k) > HOME_SEEK_MAX_M) {
        return BENCH_FAULT_LIMIT_SWITCH; /* no lower switch where one must be */
      }
      break;
    case HP_BACKOFF: /* up off the switch: it must release (NC wire broken = still HIGH) */
      integrate(a, BENCH_HOMING_FAST_M_S, BENCH_A_MAX_M_S2, dt);
      if (measuredStroke(k) - a.homing_mark > HOME_BACKOFF_M) {
        if (lowSwitch(k)) return BENCH_FAULT_LIMIT_SWITCH;
        a.homing = HP_SEEK_SLOW;
        a.vel = 0.0f;
      }
      break;
    case HP_SEEK_SLOW: /* down slowly: the switch edge is the zero */
      integrate(a, -BENCH_HOMING_SLOW_M_S, BENCH_A_MAX_M_S2, dt);
      if (lowSwitch(k)) {
        noInterrupts();
        step_count[k] -= sw_low_mark[k]; /* the contact = zero; mid travel HOME_OFFSET_M above */
        interrupts();
        a.pos = measuredStroke(k);
        a.vel = 0.0f;
        a.homing = HP_TO_MID;
      } else if (a.homing_mark - measuredStroke(k) > HOME_BACKOFF_M) {
        return BENCH_FAULT_LIMIT_SWITCH; /* not again where it first triggered */
      }
      break;
    case HP_TO_MID: /* up to mid travel with the normal motion law */
      trackAxis(a, 0.0f, 0.0f, dt);
      if (fabsf(a.pos) < 1e-5f && fabsf(a.vel) < 1e-4f) {
        a.pos = 0.0f;
        a.vel = 0.0f;
        a.homing = HP_DONE;
      }
      break;
    case HP_DONE:
      break;
  }
  return 0;
}

static void homingStep(float dt, uint32_t now_ms) {
  bool all_done = true;
  for (uint8_t k = 0; k < 3; ++k) {
    Axis &a = axes[k];
    uint16_t fault = upperSwitchFault(k, a) ? BENCH_FAULT_LIMIT_SWITCH : homingPhase(k, a, dt);
    if (fault) {
      failHoming(fault);
      return;
    }
    setStepVelocity(k, a.vel);
    all_done = all_done && a.homing == HP_DONE;
  }
  if (all_done) {
    homed = true;
    state = BENCH_STATE_IDLE;
  } else if (now_ms - homing_start_ms > BENCH_HOMING_TIMEOUT_MS) {
    failHoming(0);
  }
}

/* The loop was stalled (e.g. in a USB write the host never takes) and the step ISR braked:
 * latch the fault unless the bench was idle at rest (a stall there, e.g. an IMU probe on a
 * stuck I2C bus, endangers nothing), plan from rest, and release the ISR once at rest. */
static void handleControlStall() {
  bool active = state == BENCH_STATE_RUNNING || state == BENCH_STATE_HOMING ||
                state == BENCH_STATE_STOPPING;
  if ((stall_moving || active) && !(faults & BENCH_FAULT_CONTROL_STALL)) {
    latchFault(BENCH_FAULT_CONTROL_STALL);
  }
  for (uint8_t k = 0; k < 3; ++k) {
    axes[k].vel = 0.0f;
    setStepVelocity(k, 0.0f);
  }
  if (!stepsAtRest()) return;
  for (uint8_t k = 0; k < 3; ++k) {
    if (homed) axes[k].pos = measuredStroke(k);
  }
  control_stalled = false;
}

/* The e-stop tripped (the step ISR brakes every axis at a_estop, whatever the loop does):
 * latch ESTOP, plan from rest, and take the measured strokes once the steppers rest.  The
 * drivers stay enabled, holding: the ball screws are not self-locking, a disabled driver would
 * let the platform sink under the robot.  HOME clears it once the button is released. */
static void handleEstop() {
  if (state != BENCH_STATE_FAULT || !(faults & BENCH_FAULT_ESTOP)) latchFault(BENCH_FAULT_ESTOP);
  for (uint8_t k = 0; k < 3; ++k) {
    axes[k].vel = 0.0f;
    setStepVelocity(k, 0.0f);
    if (homed && stepsAtRest()) axes[k].pos = measuredStroke(k);
  }
}

static void controlStep(float dt, uint32_t now_ms) {
  control_ticks_ago = 0; /* feeds the step ISR's stall guard */
  sampleSwitches();
  if (estop_tripped) {
    handleEstop();
    return;
  }
  if (control_stalled) handleControlStall();
  if (state == BENCH_STATE_HOMING) {
    homingStep(dt, now_ms);
    return;
  }
  if (homed) {
    for (uint8_t k = 0; k < 3; ++k) {
      bool moving_down = axes[k].vel < 0.0f, moving_up = axes[k].vel > 0.0f;
      if ((lowSwitch(k) && moving_down) || (highSwitch(k) && moving_up)) {
        latchFault(BENCH_FAULT_LIMIT_SWITCH);
      }
      if (fabsf(measuredStroke(k)) > BENCH_STROKE_LIMIT_M + SOFT_LIMIT_MARGIN_M &&
          state != BENCH_STATE_FAULT) {
        latchFault(BENCH_FAULT_SOFT_LIMIT);
      }
    }
  }
  if (state == BENCH_STATE_RUNNING && now_ms - last_feed_ms > BENCH_COMM_TIMEOUT_MS) {
    faults |= BENCH_FAULT_COMM_TIMEOUT; /* lost host: decelerate to rest */
    beginStop(false);
  }
  uint32_t now_us = micros();
  bool all_stopped = true;
  for (uint8_t k = 0; k < 3; ++k) {
    Axis &a = axes[k];
    if (state == BENCH_STATE_RUNNING && a.has_sp) {
      float age = clampf((float)(now_us - a.sp_rx_us) * 1e-6f, 0.0f, BENCH_MAX_EXTRAPOLATION_S);
      trackAxis(a, a.sp + a.v_ff * age, a.v_ff, dt);
    } else {
      all_stopped = stopAxis(a, dt, estop_decel) && all_stopped;
    }
    setStepVelocity(k, a.vel);
  }
  if (state == BENCH_STATE_STOPPING && all_stopped) {
    state = homed ? BENCH_STATE_IDLE : BENCH_STATE_UNHOMED;
    estop_decel = false;
  }
}
