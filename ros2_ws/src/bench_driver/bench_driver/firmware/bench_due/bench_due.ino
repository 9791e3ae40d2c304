/*
 * bench_due.ino: Arduino Due firmware of the Doggo 3-DoF vibration bench.
 *
 * Three vertical ball-screw actuators (stepper + driver with STEP/DIR/EN inputs) carry the
 * platform; a second MPU9250 ("Gyro B") under the platform measures its tilt.  The host
 * (bench_driver bench_node) streams SETPOINT frames; this firmware follows them with the
 * motion law of bench_driver/motion.py (velocity feedforward + P term capped by the
 * stopping-distance speed, velocity and acceleration limits), homes against the lower limit
 * switches (checking that each releases, and that no upper switch reads triggered), enforces
 * soft limits and decelerates to rest when no SETPOINT / HEARTBEAT has arrived for
 * BENCH_COMM_TIMEOUT_MS.
 *
 * A hung loop: the SAM core's SerialUSB.write never returns when the cable is pulled (no bus
 * reset, so CDC.cpp Serial_::write still sees lineState set and uotghs_device.c UDD_Send spins
 * on TXINI), and every check above runs in loop().  So the step ISR brakes to rest when the
 * control step has not run for BENCH_CONTROL_STALL_MS (fault CONTROL_STALL once it runs
 * again), and the hardware watchdog resets the board after BENCH_WATCHDOG_MS.
 *
 * The hardware e-stop (PIN_ESTOP) has its own edge interrupt; the step ISR brakes every axis
 * once it has read pressed for BENCH_ESTOP_DEBOUNCE_MS (a hung loop too), and the host
 * relays the ESTOP fault to the whole rig (/rig/stop).  Limit switches are debounced too.
 *
 * Tabs (one sketch; Arduino concatenates the .ino files, this one first, then alphabetically):
 * bench_config.h (build options, pins, mechanics), bench_due.h (shared types, prototypes),
 * imu.ino (Gyro B), motion.ino (step ISR, motion law), state_machine.ino (control step: e-stop,
 * switches, homing, comm watchdog, stall recovery), usb_protocol.ino (frames, commands).
 *
 * The protocol (framing, ids, payload structs, CRC, limits) comes from protocol_generated.h,
 * generated from bench_driver/protocol_spec.json: never hard-code protocol numbers here.
 * See ros2_ws/src/bench_driver/PROTOCOL.md.
 *
 * Board: Arduino Due (SAM3X8E, 84 MHz).  USB: the NATIVE port (2341:003e, no auto-reset on
 * open) by default.  Never open either port at 1200 baud: that erases the flash.
 */

#include <Arduino.h>
#include <Wire.h>
#include <math.h>
#include <string.h>

#include "bench_due.h"

/* ------------------------------------------------------------------------------------------
 * State
 * ---------------------------------------------------------------------------------------- */
static const uint8_t kStepPins[3] = {PIN_STEP_0, PIN_STEP_1, PIN_STEP_2};
static const uint8_t kDirPins[3] = {PIN_DIR_0, PIN_DIR_1, PIN_DIR_2};
static const uint8_t kLowPins[3] = {PIN_LIMIT_LOW_0, PIN_LIMIT_LOW_1, PIN_LIMIT_LOW_2};
static const uint8_t kHighPins[3] = {PIN_LIMIT_HIGH_0, PIN_LIMIT_HIGH_1, PIN_LIMIT_HIGH_2};


static Axis axes[3];
static volatile int32_t step_count[3];   /* steps above the lower switch (ISR writes) */
static volatile uint32_t step_rate_q[3]; /* requested phase increment per tick (2^32 = 1 step) */
static volatile int8_t step_dir_req[3];  /* requested direction, +1 up / -1 down */
static int8_t step_dir[3];               /* direction on the DIR pin (ISR only) */
static uint32_t step_rate_now[3];        /* rate the ISR steps at (ISR only) */
static uint32_t step_phase[3];
static uint8_t dir_wait[3];              /* ticks before a step may follow a DIR change */
static bool step_high[3];
static volatile uint32_t control_ticks_ago = 0; /* step ticks since the control step ran */
static volatile bool control_stalled = false;   /* latched by the ISR, cleared by the loop */
static volatile bool stall_moving = false;      /* a stepper moved when the guard tripped */
static volatile uint32_t isr_ticks = 0;         /* step ISR ticks since boot (wraps) */
static volatile uint32_t estop_edge_tick = 0;   /* tick of the e-stop input's last edge */
static volatile uint8_t estop_level = LOW;      /* the e-stop input's level at that edge */
static volatile bool estop_tripped = false;     /* debounced press, latched by the ISR */
static uint8_t sw_low_n[3], sw_high_n[3];       /* consecutive triggered control steps */
static uint8_t sw_low_off[3] = {SWITCH_DEBOUNCE_SAMPLES, SWITCH_DEBOUNCE_SAMPLES,
                                SWITCH_DEBOUNCE_SAMPLES}; /* consecutive released steps */
static int32_t sw_low_mark[3];                  /* step count at a lower switch's contact */
static bool boot_fault = false;                 /* CRC self-test failed: never move */

static uint8_t state = BENCH_STATE_UNHOMED;
static bool homed = false;
static bool profile_set = false;
static bool setpoint_clamped = false;
static bool imu_ok = false;
static uint16_t faults = 0;
static uint16_t rx_bad_frames = 0;
static uint8_t last_setpoint_seq = 0;
static uint8_t tx_seq = 0;
static uint32_t last_feed_ms = 0;  /* last SETPOINT or HEARTBEAT */
static uint32_t last_rx_ms = 0;    /* last valid frame of any kind */
static uint32_t homing_start_ms = 0;
static uint32_t last_control_us = 0;
static uint32_t last_telemetry_ms = 0;
static bool estop_decel = false;
static bench_set_profile_t profile;
static int16_t imu_accel[3], imu_gyro[3];


/* ------------------------------------------------------------------------------------------
 * Arduino entry points
 * ---------------------------------------------------------------------------------------- */
/* Overrides the SAM core's weak watchdogSetup() (cores/arduino/watchdog.cpp,
 * _watchdogDefaultSetup: WDT_Disable), which main.cpp calls before init() and setup().  The
 * WDT mode register is write-once (system/libsam/source/wdt.c), so the WDT can only be enabled
 * here, not later in setup(). */
void watchdogSetup(void) { watchdogEnable(WATCHDOG_MS); }

void setup() {
  for (uint8_t k = 0; k < 3; ++k) {
    pinMode(kStepPins[k], OUTPUT);
    pinMode(kDirPins[k], OUTPUT);
    pinMode(kLowPins[k], INPUT_PULLUP);
    pinMode(kHighPins[k], INPUT_PULLUP);
    digitalWrite(kStepPins[k], LOW);
    step_dir[k] = step_dir_req[k] = 1;
    digitalWrite(kDirPins[k], DIR_UP_LEVEL);
    memset(&axes[k], 0, sizeof(Axis));
  }
  pinMode(PIN_ESTOP, INPUT_PULLUP); /* clears the pin's interrupt (pio.c PIO_SetInput): first */
  estop_level = (uint8_t)digitalRead(PIN_ESTOP); /* pressed at power-on: trips once debounced */
  attachInterrupt(digitalPinToInterrupt(PIN_ESTOP), estopEdge, CHANGE);
  pinMode(PIN_DRIVER_ENABLE, OUTPUT);
  digitalWrite(PIN_DRIVER_ENABLE, HIGH); /* off until HOME */
  pinMode(PIN_STATUS_LED, OUTPUT);
  BENCH_SERIAL.begin(BENCH_SERIAL_BAUD);
  imuBegin(millis());
  /* CRC self-test against the spec's check value. */
  if (bench_crc16((const uint8_t *)BENCH_CRC_CHECK_INPUT, 9) != BENCH_CRC_CHECK_VALUE) {
    faults |= BENCH_FAULT_ESTOP; /* reported as an e-stop: this board must not move */
    state = BENCH_STATE_FAULT;
    boot_fault = true;
  }
  startStepTimer();
  last_control_us = micros();
}

void loop() {
  watchdogReset();
  uint32_t now_ms = millis();
  pollSerial(now_ms);
  uint32_t now_us = micros();
  if (now_us - last_control_us >= CONTROL_PERIOD_US) {
    float dt = (float)(now_us - last_control_us) * 1e-6f;
    if (dt > 0.01f) dt = 0.01f;
    last_control_us = now_us;
    controlStep(dt, now_ms);
  }
  if (now_ms - last_telemetry_ms >= BENCH_TELEMETRY_PERIOD_MS) {
    last_telemetry_ms = now_ms;
    imuRead(now_ms);
    sendTelemetry(now_ms);
    digitalWrite(PIN_STATUS_LED, state == BENCH_STATE_RUNNING ? HIGH : LOW);
  }
}
