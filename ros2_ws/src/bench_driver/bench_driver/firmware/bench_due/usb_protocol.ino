/* usb_protocol.ino (tab of bench_due): frames out (replies, telemetry), command handlers,
 * frames in (parser with resynchronisation). */

/* ------------------------------------------------------------------------------------------
 * Frame output
 * ---------------------------------------------------------------------------------------- */
static void sendFrame(uint8_t id, const void *payload, uint8_t len) {
  uint8_t buf[BENCH_MAX_FRAME];
  buf[0] = BENCH_SOF0;
  buf[1] = BENCH_SOF1;
  buf[2] = len;
  buf[3] = id;
  buf[4] = ++tx_seq;
  if (len) memcpy(buf + BENCH_HEADER_SIZE, payload, len);
  uint16_t crc = bench_crc16(buf + 2, 3u + len);
  buf[BENCH_HEADER_SIZE + len] = (uint8_t)(crc & 0xFF);
  buf[BENCH_HEADER_SIZE + len + 1] = (uint8_t)(crc >> 8);
  BENCH_SERIAL.write(buf, BENCH_OVERHEAD + len);
}

static void sendAck(uint8_t id, uint8_t seq) {
  bench_ack_t a = {id, seq};
  sendFrame(BENCH_MSG_ACK, &a, BENCH_LEN_ACK);
}

static void sendNack(uint8_t id, uint8_t seq, uint8_t error) {
  bench_nack_t n = {id, seq, error};
  sendFrame(BENCH_MSG_NACK, &n, BENCH_LEN_NACK);
}

static uint16_t statusBits(uint32_t now_ms) {
  uint16_t b = 0;
  if (homed) b |= BENCH_STATUS_HOMED;
  if (state == BENCH_STATE_HOMING) b |= BENCH_STATUS_HOMING;
  if (state == BENCH_STATE_RUNNING) b |= BENCH_STATUS_RUNNING;
  if (state == BENCH_STATE_STOPPING) b |= BENCH_STATUS_STOPPING;
  if (now_ms - last_rx_ms < BENCH_COMM_TIMEOUT_MS) b |= BENCH_STATUS_COMM_OK;
  if (imu_ok) b |= BENCH_STATUS_IMU_OK;
  if (setpoint_clamped) b |= BENCH_STATUS_SETPOINT_CLAMPED;
  if (profile_set) b |= BENCH_STATUS_PROFILE_SET;
  if (estopPressed()) b |= BENCH_STATUS_ESTOP_PRESSED;
  return b;
}

static void sendTelemetry(uint32_t now_ms) {
  bench_telemetry_t t;
  t.due_time_us = micros();
  for (uint8_t k = 0; k < 3; ++k) {
    t.position_m[k] = homed ? measuredStroke(k) : 0.0f;
    t.velocity_m_s[k] = axes[k].vel;
    t.accel_raw[k] = imu_accel[k];
    t.gyro_raw[k] = imu_gyro[k];
  }
  t.state = state;
  t.status = statusBits(now_ms);
  t.faults = faults;
  t.rx_bad_frames = rx_bad_frames;
  t.last_setpoint_seq = last_setpoint_seq;
  sendFrame(BENCH_MSG_TELEMETRY, &t, BENCH_LEN_TELEMETRY);
  setpoint_clamped = false;
}

/* ------------------------------------------------------------------------------------------
 * Command handlers
 * ---------------------------------------------------------------------------------------- */
static void handleHello(uint8_t seq, const uint8_t *p) {
  bench_hello_t h;
  memcpy(&h, p, BENCH_LEN_HELLO);
  if (h.protocol_version != BENCH_PROTOCOL_VERSION) {
    sendNack(BENCH_MSG_HELLO, seq, BENCH_ERROR_BAD_VERSION);
    return;
  }
  bench_hello_reply_t r;
  r.protocol_version = BENCH_PROTOCOL_VERSION;
  r.firmware_version[0] = FIRMWARE_VERSION_MAJOR;
  r.firmware_version[1] = FIRMWARE_VERSION_MINOR;
  r.firmware_version[2] = FIRMWARE_VERSION_PATCH;
  r.stroke_limit_m = BENCH_STROKE_LIMIT_M;
  r.v_max_m_s = BENCH_V_MAX_M_S;
  r.a_max_m_s2 = BENCH_A_MAX_M_S2;
  sendFrame(BENCH_MSG_HELLO_REPLY, &r, BENCH_LEN_HELLO_REPLY);
}

static void handleSetProfile(uint8_t seq, const uint8_t *p) {
  bench_set_profile_t sp;
  memcpy(&sp, p, BENCH_LEN_SET_PROFILE);
  bool ok = sp.mode <= BENCH_PROFILE_MODE_OFF && isfinite(sp.delta_deg_s) &&
            isfinite(sp.epsilon_deg) && isfinite(sp.amplitude_m) && sp.amplitude_m >= 0.0f &&
            sp.amplitude_m <= BENCH_STROKE_LIMIT_M && isfinite(sp.noise_m) && sp.noise_m >= 0.0f;
  if (!ok) {
    sendNack(BENCH_MSG_SET_PROFILE, seq, BENCH_ERROR_OUT_OF_RANGE);
    return;
  }
  profile = sp;
  profile_set = true;
  sendAck(BENCH_MSG_SET_PROFILE, seq);
}

static void handleSetpoint(uint8_t seq, const uint8_t *p, uint32_t now_ms) {
  if (state != BENCH_STATE_RUNNING) return; /* ignored until START; host sees the state */
  bench_setpoint_t s;
  memcpy(&s, p, BENCH_LEN_SETPOINT);
  for (uint8_t k = 0; k < 3; ++k) {
    if (!isfinite(s.stroke_m[k])) return;
  }
  last_feed_ms = now_ms;
  last_setpoint_seq = seq;
  uint32_t now_us = micros();
  for (uint8_t k = 0; k < 3; ++k) {
    Axis &a = axes[k];
    float v = s.stroke_m[k];
    if (fabsf(v) > BENCH_STROKE_LIMIT_M) setpoint_clamped = true;
    if (a.has_sp) {
      float dt = (float)(s.host_time_us - a.sp_host_us) * 1e-6f; /* u32 wrap-safe */
      a.v_ff = (dt > 1e-4f && dt < 0.5f) ? (v - a.sp) / dt : 0.0f;
    }
    a.sp = v;
    a.sp_host_us = s.host_time_us;
    a.sp_rx_us = now_us;
    a.has_sp = true;
  }
}

static void handleStop(uint8_t seq) {
  if (state == BENCH_STATE_HOMING) homed = false;
  beginStop(false);
  sendAck(BENCH_MSG_STOP, seq);
}

static void handleHome(uint8_t seq, uint32_t now_ms) {
  if (state == BENCH_STATE_RUNNING || state == BENCH_STATE_STOPPING) {
    sendNack(BENCH_MSG_HOME, seq, BENCH_ERROR_BUSY);
    return;
  }
  if (boot_fault || (estop_tripped && !(estopReleased() && stepsAtRest()))) {
    sendNack(BENCH_MSG_HOME, seq, BENCH_ERROR_FAULT_LATCHED); /* e-stop still pressed */
    return;
  }
  estop_tripped = false; /* released: HOME is the reset */
  faults = 0;
  homed = false;
  state = BENCH_STATE_HOMING;
  homing_start_ms = now_ms;
  for (uint8_t k = 0; k < 3; ++k) {
    axes[k].homing = HP_SEEK_FAST;
    axes[k].homing_mark = measuredStroke(k); /* where the fast seek starts */
    axes[k].vel = 0.0f;
  }
  digitalWrite(PIN_DRIVER_ENABLE, LOW);
  sendAck(BENCH_MSG_HOME, seq);
}

static void handleStart(uint8_t seq, uint32_t now_ms) {
  if (state == BENCH_STATE_FAULT) {
    sendNack(BENCH_MSG_START, seq, BENCH_ERROR_FAULT_LATCHED);
    return;
  }
  if (!homed) {
    sendNack(BENCH_MSG_START, seq, BENCH_ERROR_NOT_HOMED);
    return;
  }
  if (state == BENCH_STATE_HOMING || state == BENCH_STATE_STOPPING) {
    sendNack(BENCH_MSG_START, seq, BENCH_ERROR_BUSY);
    return;
  }
  faults &= (uint16_t)~BENCH_FAULT_COMM_TIMEOUT;
  resetSetpoints();
  last_feed_ms = now_ms;
  state = BENCH_STATE_RUNNING;
  sendAck(BENCH_MSG_START, seq);
}

static void handleFrame(uint8_t id, uint8_t seq, const uint8_t *p, uint32_t now_ms) {
  last_rx_ms = now_ms;
  switch (id) {
    case BENCH_MSG_HELLO: handleHello(seq, p); break;
    case BENCH_MSG_SET_PROFILE: handleSetProfile(seq, p); break;
    case BENCH_MSG_SETPOINT: handleSetpoint(seq, p, now_ms); break;
    case BENCH_MSG_STOP: handleStop(seq); break;
    case BENCH_MSG_HOME: handleHome(seq, now_ms); break;
    case BENCH_MSG_START: handleStart(seq, now_ms); break;
    case BENCH_MSG_HEARTBEAT: last_feed_ms = now_ms; break;
    default:
      ++rx_bad_frames;
      sendNack(id, seq, BENCH_ERROR_UNKNOWN_MSG);
      break;
  }
}

/* ------------------------------------------------------------------------------------------
 * Frame input: buffer a candidate; on any failure drop one byte and rescan (resync)
 * ---------------------------------------------------------------------------------------- */
static uint8_t rx_buf[BENCH_MAX_FRAME];
static uint8_t rx_len = 0;
static uint32_t rx_last_byte_ms = 0;

/* Try to parse rx_buf; returns true if bytes were consumed (call again). */
static bool parseRx(uint32_t now_ms) {
  uint8_t i = 0;
  while (i < rx_len && rx_buf[i] != BENCH_SOF0) ++i; /* hunt for SOF0 */
  if (i > 0) {
    memmove(rx_buf, rx_buf + i, rx_len - i);
    rx_len -= i;
  }
  if (rx_len < 2) return false;
  bool drop_one = false;
  if (rx_buf[1] != BENCH_SOF1) {
    drop_one = true;
  } else if (rx_len >= BENCH_HEADER_SIZE) {
    uint8_t len = rx_buf[2];
    int expected = bench_expected_len(rx_buf[3]);
    if (len > BENCH_MAX_PAYLOAD || (expected >= 0 && len != (uint8_t)expected)) {
      drop_one = true;
      ++rx_bad_frames;
    } else if (rx_len >= BENCH_OVERHEAD + len) {
      uint16_t crc = bench_crc16(rx_buf + 2, 3u + len);
      uint16_t rx_crc = (uint16_t)rx_buf[BENCH_HEADER_SIZE + len] |
                        ((uint16_t)rx_buf[BENCH_HEADER_SIZE + len + 1] << 8);
      if (crc == rx_crc) {
        handleFrame(rx_buf[3], rx_buf[4], rx_buf + BENCH_HEADER_SIZE, now_ms);
        uint8_t n = BENCH_OVERHEAD + len;
        memmove(rx_buf, rx_buf + n, rx_len - n);
        rx_len -= n;
        return true;
      }
      drop_one = true;
      ++rx_bad_frames;
    }
  }
  if (drop_one) {
    memmove(rx_buf, rx_buf + 1, rx_len - 1);
    rx_len -= 1;
    return true;
  }
  return false;
}

static void pollSerial(uint32_t now_ms) {
  while (BENCH_SERIAL.available() > 0) {
    int c = BENCH_SERIAL.read();
    if (c < 0) break;
    if (rx_len >= BENCH_MAX_FRAME) { /* cannot hold a bigger frame: drop the oldest byte */
      memmove(rx_buf, rx_buf + 1, rx_len - 1);
      rx_len -= 1;
      faults |= BENCH_FAULT_RX_OVERFLOW;
    }
    rx_buf[rx_len++] = (uint8_t)c;
    rx_last_byte_ms = now_ms;
    while (parseRx(now_ms)) {
    }
  }
  if (rx_len > 0 && now_ms - rx_last_byte_ms > RX_INTERBYTE_TIMEOUT_MS) {
    ++rx_bad_frames; /* truncated frame */
    memmove(rx_buf, rx_buf + 1, rx_len - 1);
    rx_len -= 1;
    while (parseRx(now_ms)) {
    }
  }
}
