/* imu.ino (tab of bench_due): Gyro B (MPU9250) on Wire. */

/* ------------------------------------------------------------------------------------------
 * Gyro B (MPU9250)
 * ---------------------------------------------------------------------------------------- */
/* The chip is used only after WHO_AM_I matched, a reset and a verified configuration; any
 * failed transfer sends it back to the probe (it may have lost power: registers at defaults,
 * i.e. +-2 g / +-250 deg/s, the wrong scale for this firmware). */
enum ImuState { IMU_PROBE, IMU_RESETTING, IMU_READY };
static ImuState imu_state = IMU_PROBE;
static uint32_t imu_state_ms = 0;
#define IMU_RETRY_MS 500u /* probe period while the chip is missing or not an MPU9250 */
#define IMU_RESET_MS 100u /* PWR_MGMT_1 reset -> configurable */
#define IMU_GYRO_CONFIG 0x08u  /* +-500 deg/s (BENCH_GYRO_LSB_PER_DEG_S) */
#define IMU_ACCEL_CONFIG 0x08u /* +-4 g (BENCH_ACCEL_LSB_PER_G) */
/* A failed transfer this slow ran a Wire wait out (libraries/Wire/src/Wire.cpp counts 100000
 * polls, ~10 ms; a healthy 14-byte read at 400 kHz takes ~0.45 ms, a missing chip NACKs at
 * once): the bus is stuck.  Then Wire is left alone while the bench may move, so a stuck bus
 * stalls loop() (and trips the step ISR's stall guard) at most once in motion. */
#define IMU_SLOW_US 2000u
static bool imu_bus_stuck = false;

/* No Wire traffic now: the bus is stuck and the steppers may move. */
static bool imuQuiet() {
  bool moving = state == BENCH_STATE_RUNNING || state == BENCH_STATE_HOMING ||
                state == BENCH_STATE_STOPPING || !stepsAtRest();
  return imu_bus_stuck && moving;
}

/* Note a transfer that started at t0_us: a slow failure marks the bus stuck, a success not. */
static bool imuTimed(bool ok, uint32_t t0_us) {
  if (!ok && micros() - t0_us > IMU_SLOW_US) imu_bus_stuck = true;
  if (ok) imu_bus_stuck = false;
  return ok;
}

static bool imuWrite(uint8_t reg, uint8_t value) {
  Wire.beginTransmission(IMU_I2C_ADDR);
  Wire.write(reg);
  Wire.write(value);
  return Wire.endTransmission() == 0;
}

/* Read n registers from reg into out; false on any bus error. */
static bool imuReadRegs(uint8_t reg, uint8_t *out, uint8_t n) {
  Wire.beginTransmission(IMU_I2C_ADDR);
  Wire.write(reg);
  if (Wire.endTransmission(false) != 0 || Wire.requestFrom(IMU_I2C_ADDR, (int)n) != n) {
    return false;
  }
  for (uint8_t i = 0; i < n; ++i) out[i] = (uint8_t)Wire.read();
  return true;
}

static bool imuIdentified() {
  uint8_t who = 0;
  return imuReadRegs(0x75, &who, 1) && (who == 0x71 || who == 0x73); /* WHO_AM_I: MPU9250 */
}

static bool imuConfigure() {
  uint8_t fs[2] = {0, 0};
  return imuWrite(0x6B, 0x01) &&              /* PWR_MGMT_1: PLL clock */
         imuWrite(0x1A, 0x03) &&              /* CONFIG: DLPF 41 Hz */
         imuWrite(0x19, 0x00) &&              /* SMPLRT_DIV: 1 kHz */
         imuWrite(0x1B, IMU_GYRO_CONFIG) &&   /* GYRO_CONFIG */
         imuWrite(0x1C, IMU_ACCEL_CONFIG) &&  /* ACCEL_CONFIG */
         imuWrite(0x1D, 0x03) &&              /* ACCEL_CONFIG2: DLPF 41 Hz */
         imuReadRegs(0x1B, fs, 2) && fs[0] == IMU_GYRO_CONFIG && fs[1] == IMU_ACCEL_CONFIG;
}

static void imuEnter(ImuState s, uint32_t now_ms) {
  imu_state = s;
  imu_state_ms = now_ms;
}

/* Non-blocking bring-up: probe WHO_AM_I, reset, wait, configure and verify. */
static void imuService(uint32_t now_ms) {
  if (imu_state == IMU_PROBE && now_ms - imu_state_ms >= IMU_RETRY_MS) {
    imuEnter(IMU_PROBE, now_ms);
    if (imuIdentified() && imuWrite(0x6B, 0x80)) imuEnter(IMU_RESETTING, now_ms);
  } else if (imu_state == IMU_RESETTING && now_ms - imu_state_ms >= IMU_RESET_MS) {
    imuEnter(imuConfigure() ? IMU_READY : IMU_PROBE, now_ms);
  }
}

static void imuNoData() {
  imu_ok = false;
  memset(imu_accel, 0, sizeof(imu_accel));
  memset(imu_gyro, 0, sizeof(imu_gyro));
}

static void imuFailed(uint32_t now_ms) {
  if (imu_state == IMU_READY) imuEnter(IMU_PROBE, now_ms - IMU_RETRY_MS); /* re-probe now */
  imuNoData();
  faults |= BENCH_FAULT_IMU_FAIL;
}

static void imuBegin(uint32_t now_ms) {
  Wire.begin();
  Wire.setClock(IMU_I2C_HZ);
  imuEnter(IMU_PROBE, now_ms - IMU_RETRY_MS); /* probe at once */
  imuService(now_ms);
  if (imu_state == IMU_PROBE) imuFailed(now_ms);
}

static void imuRead(uint32_t now_ms) {
  if (imuQuiet()) {
    imuFailed(now_ms);
    return;
  }
  uint32_t t0_us = micros();
  imuService(now_ms);
  uint8_t b[14];
  if (imu_state == IMU_RESETTING) { /* coming up after a good WHO_AM_I: no data yet */
    imuNoData();
    return;
  }
  if (!imuTimed(imu_state == IMU_READY && imuReadRegs(0x3B, b, 14), t0_us)) {
    imuFailed(now_ms);
    return;
  }
  const int8_t sign[3] = {IMU_SIGN_X, IMU_SIGN_Y, IMU_SIGN_Z};
  for (uint8_t k = 0; k < 3; ++k) {
    int16_t a = (int16_t)((b[2 * k] << 8) | b[2 * k + 1]);
    int16_t g = (int16_t)((b[8 + 2 * k] << 8) | b[9 + 2 * k]);
    imu_accel[k] = (int16_t)(sign[k] * a);
    imu_gyro[k] = (int16_t)(sign[k] * g);
  }
  imu_ok = true;
  faults &= (uint16_t)~BENCH_FAULT_IMU_FAIL;
}
