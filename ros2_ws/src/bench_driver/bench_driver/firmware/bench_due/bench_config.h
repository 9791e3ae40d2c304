/* bench_config.h: build options, pins, mechanics and timing of the bench sketch (tab of
 * bench_due).  Protocol numbers come from protocol_generated.h, never from here. */
#pragma once
#include <Arduino.h>

#include "protocol_generated.h"

/* ------------------------------------------------------------------------------------------
 * Build options
 * ---------------------------------------------------------------------------------------- */
#define FIRMWARE_VERSION_MAJOR 1
#define FIRMWARE_VERSION_MINOR 0
#define FIRMWARE_VERSION_PATCH 0

/* SerialUSB = native USB port (recommended); Serial = programming port (resets on open). */
#define BENCH_SERIAL SerialUSB
#define BENCH_SERIAL_BAUD 115200 /* ignored by the native port, used by the programming port */

/* ------------------------------------------------------------------------------------------
 * Pins (Due digital pin numbers)
 * ---------------------------------------------------------------------------------------- */
#define PIN_STEP_0 2
#define PIN_STEP_1 3
#define PIN_STEP_2 4
#define PIN_DIR_0 5
#define PIN_DIR_1 6
#define PIN_DIR_2 7
#define PIN_DRIVER_ENABLE 8   /* shared, active LOW */
#define PIN_LIMIT_LOW_0 22    /* home switches at the bottom of travel */
#define PIN_LIMIT_LOW_1 23
#define PIN_LIMIT_LOW_2 24
#define PIN_LIMIT_HIGH_0 25   /* over-travel switches at the top */
#define PIN_LIMIT_HIGH_1 26
#define PIN_LIMIT_HIGH_2 27
#define PIN_ESTOP 28          /* NC mushroom button to GND (its own edge interrupt) */
#define PIN_STATUS_LED 13
/* Switches are normally-closed to GND with INPUT_PULLUP: HIGH = triggered or wire broken. */
#define SWITCH_TRIGGERED HIGH
/* Gyro B: MPU9250 on Wire (SDA 20, SCL 21) */
#define IMU_I2C_ADDR 0x68
#define IMU_I2C_HZ 400000

/* ------------------------------------------------------------------------------------------
 * Mechanics
 * ---------------------------------------------------------------------------------------- */
#define SCREW_LEAD_M 0.005f         /* SFU1605 ball screw: 5 mm per turn */
#define MOTOR_STEPS_PER_REV 200.0f  /* 1.8 deg stepper */
#define MICROSTEPS 4.0f
#define STEPS_PER_M (MOTOR_STEPS_PER_REV * MICROSTEPS / SCREW_LEAD_M) /* 160000 = 160 /mm */
#define DIR_UP_LEVEL HIGH            /* DIR level that moves an actuator up */
#define HOME_OFFSET_M BENCH_LOWER_SWITCH_M /* lower switch -> mid travel (stroke 0), spec */
#define HOME_BACKOFF_M BENCH_HOME_BACKOFF_M /* back-off after the first switch contact */
/* The fast seek finds the lower switch within the travel between the switches (+ margin). */
#define HOME_SEEK_MAX_M (BENCH_LOWER_SWITCH_M + BENCH_UPPER_SWITCH_M + HOME_BACKOFF_M)
#define SOFT_LIMIT_MARGIN_M BENCH_SOFT_LIMIT_MARGIN_M /* beyond limit + margin = fault */
#define STEP_ISR_HZ 50000u           /* step pulse timer; max step rate = STEP_ISR_HZ / 2 */
/* Stepper driver assumed: TB6600 / DM542 class, opto inputs wired common-cathode (the Due
 * drives PUL+ / DIR+), a step on the rising PUL edge.  Their datasheets ask DIR to be set
 * >= 5 us ahead of that edge; the step ISR changes DIR and then issues no step for
 * DIR_SETUP_TICKS ticks (>= DIR_SETUP_US), and a STEP pulse lasts one tick (20 us >= 2.5 us). */
#define DIR_SETUP_US 5u
#define DIR_SETUP_TICKS ((DIR_SETUP_US * STEP_ISR_HZ + 999999u) / 1000000u)
/* The step ISR brakes to rest at a_estop when the control step has not run for this long. */
#define CONTROL_STALL_TICKS (BENCH_CONTROL_STALL_MS * (STEP_ISR_HZ / 1000u))
/* Hardware watchdog (SAM WDT, 1/256 s resolution): resets the board when loop() hangs. */
#define WATCHDOG_MS BENCH_WATCHDOG_MS
#define CONTROL_PERIOD_US 1000u      /* motion law at 1 kHz */
/* Debounce.  pinMode(INPUT_PULLUP) leaves the SAM's PIO input filter off (ArduinoCore-sam
 * wiring_digital.c pinMode -> pio.c PIO_SetInput without PIO_DEBOUNCE: PIO_IFDR), so contact
 * bounce and EMI glitches reach digitalRead.  The e-stop trips once its input has read
 * triggered for ESTOP_DEBOUNCE_TICKS step-ISR ticks since its last edge (edge interrupt,
 * attachInterrupt CHANGE); a limit switch counts as triggered after SWITCH_DEBOUNCE_SAMPLES
 * consecutive triggered control steps (the first of them marks the contact). */
#define ESTOP_DEBOUNCE_TICKS (BENCH_ESTOP_DEBOUNCE_MS * (STEP_ISR_HZ / 1000u))
#define SWITCH_DEBOUNCE_SAMPLES (BENCH_SWITCH_DEBOUNCE_MS * 1000u / CONTROL_PERIOD_US + 1u)
#define RX_INTERBYTE_TIMEOUT_MS 20u  /* partial frame older than this = truncated */

/* Gyro B mounted chip-down under the platform: platform = sensor rotated 180 deg about x. */
#define IMU_SIGN_X 1
#define IMU_SIGN_Y -1
#define IMU_SIGN_Z -1

static_assert(BENCH_V_MAX_M_S * STEPS_PER_M <= STEP_ISR_HZ / 2,
              "BENCH_V_MAX_M_S needs a faster step timer");
static_assert(DIR_SETUP_TICKS >= 1 && DIR_SETUP_TICKS * 1000000u >= DIR_SETUP_US * STEP_ISR_HZ,
              "DIR setup time");
static_assert(CONTROL_STALL_TICKS * 1000u > 2u * CONTROL_PERIOD_US * (STEP_ISR_HZ / 1000u),
              "the stall guard must allow a late control step");
/* A soft-limit fault at limit + margin, braking at a_estop, stops short of both switches. */
static_assert(BENCH_STROKE_LIMIT_M + SOFT_LIMIT_MARGIN_M +
                      BENCH_V_MAX_M_S * BENCH_V_MAX_M_S / (2.0f * BENCH_A_ESTOP_M_S2) <
                  (BENCH_LOWER_SWITCH_M < BENCH_UPPER_SWITCH_M ? BENCH_LOWER_SWITCH_M
                                                               : BENCH_UPPER_SWITCH_M),
              "the soft stroke limit leaves no room before a limit switch");
