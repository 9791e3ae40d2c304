/* motion.ino (tab of bench_due): the step ISR and the motion law. */

/* ------------------------------------------------------------------------------------------
 * Step generation: TC1 channel 0 (TC3_Handler) at STEP_ISR_HZ, phase accumulator per axis
 * ---------------------------------------------------------------------------------------- */
/* Rates are capped at 0.5 step per tick, so two steps are always >= 2 ticks apart and the
 * pulse set high in one tick can be ended in the next without losing phase.  Only this ISR
 * writes STEP and DIR and counts steps, so the count always follows the DIR pin. */
static const float kTicksPerS = (float)STEP_ISR_HZ;
static const uint32_t kBrakeQ = /* rate decrement per tick braking at a_estop */
    (uint32_t)(BENCH_A_ESTOP_M_S2 * STEPS_PER_M / (kTicksPerS * kTicksPerS) * 4294967296.0f);

/* Rate of axis k this tick: the request, or braking at a_estop (loop stalled, e-stop). */
static uint32_t tickRate(uint8_t k, bool stalled) {
  if (!stalled) return step_rate_now[k] = step_rate_q[k];
  uint32_t r = step_rate_now[k];
  return step_rate_now[k] = r > kBrakeQ ? r - kBrakeQ : 0u;
}

/* Apply a requested direction change; true while steps must wait for the DIR setup time. */
static bool dirSetup(uint8_t k, bool stalled) {
  if (!stalled && step_dir_req[k] != step_dir[k]) {
    step_dir[k] = step_dir_req[k];
    digitalWrite(kDirPins[k], step_dir[k] > 0 ? DIR_UP_LEVEL : !DIR_UP_LEVEL);
    dir_wait[k] = DIR_SETUP_TICKS;
    return true;
  }
  if (dir_wait[k] > 0) --dir_wait[k];
  return dir_wait[k] > 0;
}

/* The e-stop input's edge interrupt (attachInterrupt CHANGE, WInterrupts.c PIOD_Handler): its
 * level and when it changed; the step ISR decides when a press has held long enough. */
void estopEdge() {
  estop_level = (uint8_t)digitalRead(PIN_ESTOP);
  estop_edge_tick = isr_ticks;
}

/* True once the e-stop input has read pressed for the debounce time (ISR context). */
static bool estopHeld() {
  return estop_level == SWITCH_TRIGGERED && isr_ticks - estop_edge_tick >= ESTOP_DEBOUNCE_TICKS;
}

/* True once the e-stop input has read released for the debounce time (ISR context). */
static bool estopReleasedHeld() {
  return estop_level != SWITCH_TRIGGERED && isr_ticks - estop_edge_tick >= ESTOP_DEBOUNCE_TICKS;
}

void stepTick() {
  ++isr_ticks;
  if (control_ticks_ago < CONTROL_STALL_TICKS) {
    ++control_ticks_ago;
  } else if (!control_stalled) { /* the stall guard trips: brake; note whether anything moved */
    control_stalled = true;
    stall_moving = (step_rate_now[0] | step_rate_now[1] | step_rate_now[2]) != 0u;
  }
  if (!estop_tripped && estopHeld()) estop_tripped = true; /* in the ISR: a hung loop too */
  bool stalled = control_stalled || estop_tripped;         /* brake at a_estop */
  for (uint8_t k = 0; k < 3; ++k) {
    if (step_high[k]) {
      digitalWrite(kStepPins[k], LOW);
      step_high[k] = false;
    }
    uint32_t rate = tickRate(k, stalled);
    if (dirSetup(k, stalled)) continue;
    uint32_t before = step_phase[k];
    step_phase[k] += rate;
    if (step_phase[k] < before) { /* overflow: one step */
      digitalWrite(kStepPins[k], HIGH);
      step_high[k] = true;
      step_count[k] += step_dir[k];
    }
  }
}

#if defined(ARDUINO_SAM_DUE)
void TC3_Handler() {
  TC_GetStatus(TC1, 0);
  stepTick();
}

static void startStepTimer() {
  pmc_set_writeprotect(false);
  pmc_enable_periph_clk(ID_TC3);
  TC_Configure(TC1, 0, TC_CMR_WAVE | TC_CMR_WAVSEL_UP_RC | TC_CMR_TCCLKS_TIMER_CLOCK1);
  TC_SetRC(TC1, 0, VARIANT_MCK / 2 / STEP_ISR_HZ); /* TIMER_CLOCK1 = MCK / 2 */
  TC_Start(TC1, 0);
  TC1->TC_CHANNEL[0].TC_IER = TC_IER_CPCS;
  TC1->TC_CHANNEL[0].TC_IDR = ~TC_IER_CPCS;
  NVIC_EnableIRQ(TC3_IRQn);
}
#else
static void startStepTimer() {} /* host syntax check: the test harness calls stepTick() */
#endif

/* Request one axis's step rate from its planned velocity [m/s] (the ISR sets DIR). */
static void setStepVelocity(uint8_t k, float v) {
  float steps_per_tick = fabsf(v) * STEPS_PER_M / (float)STEP_ISR_HZ;
  if (steps_per_tick > 0.499f) steps_per_tick = 0.499f;
  uint32_t rate = (uint32_t)(steps_per_tick * 4294967296.0f);
  noInterrupts(); /* direction and rate change together */
  if (rate > 0) step_dir_req[k] = v > 0.0f ? 1 : -1;
  step_rate_q[k] = rate;
  interrupts();
}

/* True once the ISR has braked every axis to rest. */
static bool stepsAtRest() {
  noInterrupts();
  bool rest = step_rate_now[0] == 0 && step_rate_now[1] == 0 && step_rate_now[2] == 0;
  interrupts();
  return rest;
}

static float measuredStroke(uint8_t k) {
  int32_t steps;
  noInterrupts();
  steps = step_count[k];
  interrupts();
  return (float)steps / STEPS_PER_M - HOME_OFFSET_M;
}

/* ------------------------------------------------------------------------------------------
 * Motion law (bench_driver/motion.py AxisTracker)
 * ---------------------------------------------------------------------------------------- */
static float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }

static void integrate(Axis &a, float v_des, float acc, float dt) {
  float dv = clampf(v_des - a.vel, -acc * dt, acc * dt);
  float v_new = a.vel + dv;
  a.pos += 0.5f * (a.vel + v_new) * dt;
  a.vel = v_new;
}

/* The fastest speed toward the soft limit from pos that a_max still stops at the limit. */
static float limitSpeed(float room) { return sqrtf(2.0f * BENCH_A_MAX_M_S2 * fmaxf(room, 0.0f)); }

static void trackAxis(Axis &a, float target, float v_ff, float dt) {
  /* A target beyond the soft limit is clamped and its feedforward dropped, and the speed toward
   * the limit is capped by the stopping speed: the feedforward alone once carried the axis
   * v^2 / (2 a_max) = 3.6 mm past the limit at 0.12 m/s (SOFT_LIMIT at limit + 2 mm). */
  if (target > BENCH_STROKE_LIMIT_M || target < -BENCH_STROKE_LIMIT_M) v_ff = 0.0f;
  target = clampf(target, -BENCH_STROKE_LIMIT_M, BENCH_STROKE_LIMIT_M);
  float e = target - a.pos;
  float mag = fminf(BENCH_KP_PER_S * fabsf(e), sqrtf(2.0f * BENCH_A_MAX_M_S2 * fabsf(e)));
  float v_fb = copysignf(mag, e);
  float v_des = clampf(v_ff, -BENCH_V_MAX_M_S, BENCH_V_MAX_M_S) + v_fb;
  float v_up = fminf(BENCH_V_MAX_M_S, limitSpeed(BENCH_STROKE_LIMIT_M - a.pos));
  float v_down = fminf(BENCH_V_MAX_M_S, limitSpeed(BENCH_STROKE_LIMIT_M + a.pos));
  integrate(a, clampf(v_des, -v_down, v_up), BENCH_A_MAX_M_S2, dt);
}

/* Decelerate to rest; true once stopped. */
static bool stopAxis(Axis &a, float dt, bool emergency) {
  integrate(a, 0.0f, emergency ? BENCH_A_ESTOP_M_S2 : BENCH_A_MAX_M_S2, dt);
  return a.vel == 0.0f;
}

static void resetSetpoints() {
  for (uint8_t k = 0; k < 3; ++k) {
    axes[k].has_sp = false;
    axes[k].v_ff = 0.0f;
  }
}

static void beginStop(bool emergency) {
  if (state == BENCH_STATE_RUNNING || state == BENCH_STATE_HOMING) state = BENCH_STATE_STOPPING;
  estop_decel = emergency;
  resetSetpoints();
}

static void latchFault(uint16_t bit) {
  faults |= bit;
  beginStop(true);
  state = BENCH_STATE_FAULT;
}
