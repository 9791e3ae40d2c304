/* bench_due.h: the types and the functions the tabs of the bench sketch share (Arduino
 * concatenates the .ino tabs, main first, then alphabetically: these declarations let
 * any tab call any other, whatever the order). */
#pragma once
#include <stdint.h>

#include "bench_config.h"

enum HomingPhase { HP_SEEK_FAST, HP_BACKOFF, HP_SEEK_SLOW, HP_TO_MID, HP_DONE };

struct Axis {
  float pos;        /* planned stroke above mid travel [m] */
  float vel;        /* planned velocity [m/s] */
  float sp;         /* latest setpoint [m] */
  float v_ff;       /* feedforward velocity from the setpoint stream [m/s] */
  uint32_t sp_host_us;
  uint32_t sp_rx_us;
  bool has_sp;
  HomingPhase homing;
  float homing_mark; /* where the fast seek / the back-off started */
};

/* motion.ino */
void stepTick();
void estopEdge();
static void startStepTimer();
static void setStepVelocity(uint8_t k, float v);
static bool stepsAtRest();
static float measuredStroke(uint8_t k);
static void trackAxis(Axis &a, float target, float v_ff, float dt);
static bool stopAxis(Axis &a, float dt, bool emergency);
static void integrate(Axis &a, float v_des, float acc, float dt);
static void resetSetpoints();
static void beginStop(bool emergency);
static void latchFault(uint16_t bit);
/* imu.ino */
static void imuBegin(uint32_t now_ms);
static void imuRead(uint32_t now_ms);
/* state_machine.ino */
static void controlStep(float dt, uint32_t now_ms);
/* usb_protocol.ino */
static void pollSerial(uint32_t now_ms);
static void sendTelemetry(uint32_t now_ms);
