/* Runs bench_due.ino on the host (tests only).
 *
 * stdin: records [u32 t_ms][u16 n][n bytes] (little-endian), each delivered to the serial port
 * t_ms after setup() returned.  argv[1] = milliseconds to run after setup(); then key=value:
 *   trace=PATH     event log, times in us: "D t axis level" DIR pin change, "S t axis level"
 *                  STEP rising edge (level = the DIR pin then), "W t period" watchdog enabled,
 *                  "R t" watchdog reset, "B t" a USB write blocks, "C t reg value" acked I2C
 *                  register write, "I t accel_config gyro_config" IMU data read
 *   unplug_ms=N    the USB cable is pulled N ms after setup (see HostSerial::write)
 *   in_stall_ms=N, in_stall_for_ms=D  from N ms the host takes no IN packets for D ms (a
 *                  hung host with the port open)
 *   preempt_dir=1  the step ISR fires 1 us after each DIR write made outside it (the worst
 *                  interleaving of loop() and the timer interrupt for a DIR change)
 *   jerk_ms=N      every N ms the harness flips axis 0's planned velocity (+-0.148 m/s)
 *   low_broken=K   axis K's lower switch reads triggered always (broken NC wire)
 *   high_stuck=K   axis K's upper switch reads triggered always
 *   imu_from_ms=N  the MPU9250 answers only from N ms after setup (NACKs before)
 *   imu_who=V      its WHO_AM_I (default 0x71 = MPU9250)
 *   i2c_stuck_ms=N, i2c_wait_us=W  from N ms the I2C bus is stuck (a line held low, no NACK):
 *                  each Wire wait runs its 100000-poll counter out, W us (default 10000, an
 *                  estimate), endTransmission fails after one (error 2), requestFrom after its
 *                  first byte's and the TXCOMP wait (Wire.cpp), returning 0 bytes
 *   estop_ms=N, estop_release_ms=M  the e-stop button is pressed at N ms (released at M)
 *   bounce_us=B    every contact change (e-stop press / release, a motor crossing a limit
 *                  switch) chatters for B us before it settles: 7 levels, new, old, new, ...
 *   glitch_us=G, estop_glitch_ms=N, low_glitch_ms=N  a G us pulse that reads triggered
 *                  on the e-stop input / axis 0's lower switch at N ms (EMI), then released
 * stdout = every byte the host received; stderr = "count K n" (the firmware's step counter)
 * and "pos K n" (steps the motor made, above its lower switch) per axis, "wdt_max_gap_us n"
 * (longest time between watchdogReset calls), "t0_us n" (when setup() returned),
 * "driver_enable_level n" (the drivers' enable pin at the end, LOW = enabled).
 *
 * Timing: the step ISR (stepTick) runs every 20 us, loop() every 100 us.  The motor starts 2000
 * steps above its lower switch (pins 22-24, triggered at or below it); the upper switches (pins
 * 25-27) sit 0.19 m above it; drivers are taken as enabled.  The e-stop input (pin 28) has
 * its edge interrupt (attachInterrupt, WInterrupts.c: the PIO handler calls the pin's callback
 * on each edge, CHANGE = both) run at the edge's time, between step ticks; pinMode INPUT_PULLUP
 * leaves the PIO input filter off (pio.c PIO_SetInput), so bounce reaches the pins. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <string>
#include <vector>

#include "Arduino.h"
#include "Wire.h"

struct WatchdogReset {};
struct EndOfRun {};

struct Options {
  uint32_t unplug_ms = UINT32_MAX;
  uint32_t in_stall_ms = UINT32_MAX, in_stall_for_ms = 0;
  bool preempt_dir = false;
  uint32_t jerk_ms = 0;
  int low_broken = -1;
  int high_stuck = -1;
  uint32_t imu_from_ms = 0;
  int imu_who = 0x71;
  uint32_t estop_ms = UINT32_MAX, estop_release_ms = UINT32_MAX;
  uint32_t bounce_us = 0, glitch_us = 0;
  uint32_t estop_glitch_ms = UINT32_MAX, low_glitch_ms = UINT32_MAX;
  uint32_t i2c_stuck_ms = UINT32_MAX, i2c_wait_us = 10000;
};
static Options g_opt;
static FILE *g_trace = nullptr;

/* ---- clock and the step timer ---- */
static const uint64_t kTickUs = 20, kLoopUs = 100;
static uint64_t g_us = 0, g_next_tick = kTickUs, g_t0 = 0, g_end = UINT64_MAX;
static bool g_in_isr = false;
static int g_irq_off = 0;
void stepTick(); /* the sketch's step ISR body */

/* True once ms have passed since setup() returned (0: always). */
static bool elapsedMs(uint32_t ms) {
  return ms == 0 || (g_us >= g_t0 && g_us - g_t0 >= 1000ull * ms);
}

/* ---- SAM watchdog (cores/arduino/watchdog.cpp over system/libsam/source/wdt.c) ---- */
static bool g_wdt_mr_written = false;
static bool g_wdt_on = true; /* wdt.c: the WDT runs at reset, 16 s period */
static uint64_t g_wdt_period = 0xFFFull * 1000000 / 256, g_wdt_fed = 0, g_wdt_max_gap = 0;

static void wdtWriteMode(bool on, uint32_t counts) {
  if (g_wdt_mr_written) return; /* wdt.c: WDT_MR can be written only once */
  g_wdt_mr_written = true;
  g_wdt_on = on;
  g_wdt_period = counts * 1000000ull / 256; /* slow clock 32768 Hz / 128 */
  g_wdt_fed = g_us;
  if (on && g_trace) fprintf(g_trace, "W %llu %llu\n", (unsigned long long)g_us,
                             (unsigned long long)g_wdt_period);
}

void watchdogEnable(uint32_t timeout) { /* watchdog.cpp: ms -> counts, clamped to 1..0xFFF */
  timeout = timeout * 256 / 1000;
  if (timeout == 0) timeout = 1;
  else if (timeout > 0xFFF) timeout = 0xFFF;
  wdtWriteMode(true, timeout);
}
void watchdogDisable(void) { wdtWriteMode(false, 0); }
void watchdogReset(void) {
  if (g_wdt_on && g_us - g_wdt_fed > g_wdt_max_gap) g_wdt_max_gap = g_us - g_wdt_fed;
  g_wdt_fed = g_us;
}

static void wdtCheck() {
  if (!g_wdt_on || g_us - g_wdt_fed <= g_wdt_period) return;
  if (g_trace) fprintf(g_trace, "R %llu\n", (unsigned long long)g_us);
  throw WatchdogReset();
}

/* ---- the e-stop input's edges and its interrupt (WInterrupts.c attachInterrupt) ---- */
static void (*g_estop_cb)(void) = nullptr;
static std::vector<std::pair<uint64_t, int>> g_estop_edges; /* (t_us absolute, level) */
static size_t g_estop_next = 0;
static int g_estop_level = LOW;

/* A contact change at t to level: with bounce, 7 levels over bounce_us ending at level. */
static void addContactChange(uint64_t t, int level) {
  int n = g_opt.bounce_us ? 7 : 1;
  for (int i = 0; i < n; ++i) {
    uint64_t at = t + (uint64_t)g_opt.bounce_us * i / 6;
    g_estop_edges.push_back({at, (n - 1 - i) % 2 == 0 ? level : !level});
  }
}

/* The e-stop's schedule, once setup() has returned (times from then). */
static void scheduleEstop() {
  uint64_t t0 = g_t0;
  if (g_opt.estop_glitch_ms != UINT32_MAX) {
    g_estop_edges.push_back({t0 + 1000ull * g_opt.estop_glitch_ms, HIGH});
    g_estop_edges.push_back({t0 + 1000ull * g_opt.estop_glitch_ms + g_opt.glitch_us, LOW});
  }
  if (g_opt.estop_ms != UINT32_MAX) addContactChange(t0 + 1000ull * g_opt.estop_ms, HIGH);
  if (g_opt.estop_release_ms != UINT32_MAX) {
    addContactChange(t0 + 1000ull * g_opt.estop_release_ms, LOW);
  }
}

/* Edges up to t: each changes the pin, then its interrupt runs (CHANGE: every edge). */
static void deliverEdges(uint64_t t) {
  while (g_estop_next < g_estop_edges.size() && g_estop_edges[g_estop_next].first <= t) {
    const auto &e = g_estop_edges[g_estop_next++];
    if (e.first > g_us) g_us = e.first;
    if (e.second == g_estop_level) continue;
    g_estop_level = e.second;
    g_in_isr = true;
    if (g_estop_cb) g_estop_cb();
    g_in_isr = false;
  }
}

void attachInterrupt(uint32_t pin, void (*callback)(void), uint32_t mode) {
  if (pin == 28 && mode == CHANGE) g_estop_cb = callback; /* PIN_ESTOP */
}

/* Let time run to t: the timer interrupts due meanwhile, the watchdog, the end of the run. */
static void advanceTo(uint64_t t) {
  while (g_next_tick <= t) {
    deliverEdges(g_next_tick);
    g_us = g_next_tick;
    g_next_tick += kTickUs;
    wdtCheck();
    g_in_isr = true;
    stepTick();
    g_in_isr = false;
    if (g_us >= g_end) throw EndOfRun();
  }
  deliverEdges(t);
  if (t > g_us) g_us = t;
  wdtCheck();
  if (g_us >= g_end) throw EndOfRun();
}

uint32_t millis() { return (uint32_t)(g_us / 1000); }
uint32_t micros() { return (uint32_t)g_us; }
void delay(uint32_t ms) { advanceTo(g_us + 1000ull * ms); }
void noInterrupts() { ++g_irq_off; }
void interrupts() { --g_irq_off; }

/* ---- USB CDC (cores/arduino/USB/CDC.cpp, USBCore.cpp; system/libsam/source/uotghs_device.c) */
struct Chunk {
  uint32_t t_ms;
  std::vector<uint8_t> data;
};
static std::vector<Chunk> g_chunks;
static size_t g_chunk = 0;
static std::vector<uint8_t> g_rx, g_tx;
static size_t g_rx_pos = 0;
static std::vector<uint8_t> g_banked; /* CDC_TX packets the host has not taken yet */
static int g_in_banks_full = 0;        /* EP_TYPE_BULK_IN has 2 banks */

static bool usbPlugged() { return !elapsedMs(g_opt.unplug_ms); }
static bool usbTakesPackets() {
  bool stalled = elapsedMs(g_opt.in_stall_ms) &&
                 !elapsedMs(g_opt.in_stall_ms + g_opt.in_stall_for_ms);
  return usbPlugged() && !stalled;
}

static void flushBanks() {
  g_tx.insert(g_tx.end(), g_banked.begin(), g_banked.end());
  g_banked.clear();
  g_in_banks_full = 0;
}

/* One UDD_Send: wait for a free bank (TXINI), then hand the packet over. */
static void uddSend(const uint8_t *data, size_t n) {
  bool traced = false;
  while (g_in_banks_full >= 2 && !usbTakesPackets()) {
    if (!traced && g_trace) fprintf(g_trace, "B %llu\n", (unsigned long long)g_us);
    traced = true;
    advanceTo(g_us + 1);
  }
  if (usbTakesPackets()) {
    flushBanks();
    g_tx.insert(g_tx.end(), data, data + n);
  } else {
    g_banked.insert(g_banked.end(), data, data + n);
    ++g_in_banks_full;
  }
}

static void deliverRx() { /* nothing arrives once the cable is out */
  while (g_chunk < g_chunks.size() && elapsedMs(g_chunks[g_chunk].t_ms)) {
    const Chunk &c = g_chunks[g_chunk++];
    if (usbPlugged()) g_rx.insert(g_rx.end(), c.data.begin(), c.data.end());
  }
}

void HostSerial::begin(uint32_t) {}
int HostSerial::available(void) { return (int)(g_rx.size() - g_rx_pos); }
int HostSerial::read(void) { return g_rx_pos < g_rx.size() ? g_rx[g_rx_pos++] : -1; }

/* Serial_::write -> USBD_Send: 512-byte packets, each through UDD_Send, which first spins until
 * the IN endpoint has a free bank (TXINI).  A pulled cable causes no bus reset, so lineState
 * and _usbConfiguration stay set: two packets fill the banks and the third write spins for
 * ever (the timer ISR still runs; only the watchdog ends it). */
size_t HostSerial::write(const uint8_t *buffer, size_t size) {
  for (size_t sent = 0; sent < size; sent += 512) {
    uddSend(buffer + sent, size - sent < 512 ? size - sent : 512);
  }
  return size;
}
HostSerial SerialUSB, Serial;

/* ---- MPU9250 behind Wire ---- */
static uint8_t g_mpu[128];
static std::vector<uint8_t> g_wire_tx, g_wire_rx;
static size_t g_wire_rx_pos = 0;
static uint8_t g_mpu_reg = 0;

static void mpuPowerOn() { /* register defaults: +-2 g, +-250 deg/s */
  memset(g_mpu, 0, sizeof(g_mpu));
  g_mpu[0x6B] = 0x01;
}
static bool mpuPresent() { return elapsedMs(g_opt.imu_from_ms); }

static uint8_t mpuRegister(uint8_t reg) {
  int16_t az = (int16_t)-(16384 >> ((g_mpu[0x1C] >> 3) & 3)); /* -1 g: the chip faces down */
  if (reg == 0x75) return (uint8_t)g_opt.imu_who;
  if (reg == 0x3F) return (uint8_t)((uint16_t)az >> 8);
  if (reg == 0x40) return (uint8_t)(az & 0xFF);
  if (reg >= 0x3B && reg <= 0x48) return 0;
  return g_mpu[reg & 0x7F];
}

static void mpuWrite(uint8_t reg, uint8_t value) {
  if (g_trace) fprintf(g_trace, "C %llu %u %u\n", (unsigned long long)g_us, reg, value);
  if (reg == 0x6B && (value & 0x80)) mpuPowerOn(); /* H_RESET */
  else g_mpu[reg & 0x7F] = value;
}

void HostWire::begin() {}
void HostWire::setClock(uint32_t) {}
void HostWire::beginTransmission(uint8_t) { g_wire_tx.clear(); }
void HostWire::beginTransmission(int address) { beginTransmission((uint8_t)address); }
size_t HostWire::write(uint8_t data) {
  g_wire_tx.push_back(data);
  return 1;
}
uint8_t HostWire::endTransmission(void) { return endTransmission((uint8_t)1); }
static bool i2cStuck() { return g_opt.i2c_stuck_ms != UINT32_MAX && elapsedMs(g_opt.i2c_stuck_ms); }

uint8_t HostWire::endTransmission(uint8_t) {
  if (i2cStuck()) {
    advanceTo(g_us + g_opt.i2c_wait_us); /* TWI_WaitByteSent(address) times out */
    return 2;
  }
  if (!mpuPresent()) return 2; /* NACK on address */
  if (!g_wire_tx.empty()) g_mpu_reg = g_wire_tx[0];
  if (g_wire_tx.size() == 2) mpuWrite(g_wire_tx[0], g_wire_tx[1]);
  return 0;
}
uint8_t HostWire::requestFrom(int address, int quantity) {
  return requestFrom((uint8_t)address, (uint8_t)quantity);
}
uint8_t HostWire::requestFrom(uint8_t, uint8_t quantity) {
  g_wire_rx.clear();
  g_wire_rx_pos = 0;
  if (i2cStuck()) {
    advanceTo(g_us + 2ull * g_opt.i2c_wait_us); /* a byte's wait, then TXCOMP's */
    return 0;
  }
  if (!mpuPresent()) return 0;
  if (g_mpu_reg == 0x3B && g_trace) {
    fprintf(g_trace, "I %llu %u %u\n", (unsigned long long)g_us, g_mpu[0x1C], g_mpu[0x1B]);
  }
  for (uint8_t i = 0; i < quantity; ++i) g_wire_rx.push_back(mpuRegister(g_mpu_reg++));
  return quantity;
}
int HostWire::available(void) { return (int)(g_wire_rx.size() - g_wire_rx_pos); }
int HostWire::read(void) {
  return g_wire_rx_pos < g_wire_rx.size() ? g_wire_rx[g_wire_rx_pos++] : -1;
}
HostWire Wire;

/* The sketch: its main tab, then the other tabs in the Arduino builder's order (alphabetical);
 * a sketch folder without them (an older single-file sketch) builds too. */
#include "bench_due.ino"
#if __has_include("imu.ino")
#include "imu.ino"
#endif
#if __has_include("motion.ino")
#include "motion.ino"
#endif
#if __has_include("state_machine.ino")
#include "state_machine.ino"
#endif
#if __has_include("usb_protocol.ino")
#include "usb_protocol.ino"
#endif

/* ---- pins (after the sketch: its pin numbers and STEPS_PER_M) ---- */
static const int32_t kStartSteps = 2000;                            /* above the lower switch */
static const int32_t kUpperSwitchSteps = (int32_t)(0.19f * STEPS_PER_M); /* 95 mm each side */
static uint8_t g_pin[64];
static int32_t g_pos[3] = {kStartSteps, kStartSteps, kStartSteps};
static uint64_t g_low_change[3] = {UINT64_MAX, UINT64_MAX, UINT64_MAX}; /* last contact change */
static uint64_t g_high_change[3] = {UINT64_MAX, UINT64_MAX, UINT64_MAX};
static const uint8_t kStep[3] = {PIN_STEP_0, PIN_STEP_1, PIN_STEP_2};
static const uint8_t kDir[3] = {PIN_DIR_0, PIN_DIR_1, PIN_DIR_2};

static int axisOf(const uint8_t *pins, uint8_t pin) {
  for (int k = 0; k < 3; ++k) {
    if (pins[k] == pin) return k;
  }
  return -1;
}

/* preempt_dir: a DIR write of axis k from loop() that the timer interrupt follows at once. */
static bool dirPreempted(int k) {
  return k >= 0 && g_opt.preempt_dir && !g_in_isr && g_irq_off == 0;
}

void pinMode(uint8_t, uint8_t) {}
void digitalWrite(uint8_t pin, uint8_t value) {
  int k = axisOf(kDir, pin);
  bool preempted = dirPreempted(k);
  if (preempted && g_next_tick - 1 > g_us) g_us = g_next_tick - 1; /* 1 us before the tick */
  uint8_t old = g_pin[pin & 63];
  g_pin[pin & 63] = value;
  if (k >= 0 && old != value && g_trace) {
    fprintf(g_trace, "D %llu %d %u\n", (unsigned long long)g_us, k, value);
  }
  int s = axisOf(kStep, pin);
  if (s >= 0 && old == LOW && value == HIGH) { /* the driver steps on the rising edge */
    uint8_t dir = g_pin[kDir[s]];
    bool low = g_pos[s] <= 0, high = g_pos[s] >= kUpperSwitchSteps;
    g_pos[s] += dir == DIR_UP_LEVEL ? 1 : -1;
    if (low != (g_pos[s] <= 0)) g_low_change[s] = g_us;
    if (high != (g_pos[s] >= kUpperSwitchSteps)) g_high_change[s] = g_us;
    if (g_trace) fprintf(g_trace, "S %llu %d %u\n", (unsigned long long)g_us, s, dir);
  }
  if (preempted) advanceTo(g_next_tick);
}

/* A switch contact that changed at ``changed`` to ``contact``: chattering for bounce_us. */
static bool bouncing(bool contact, uint64_t changed) {
  if (changed == UINT64_MAX || g_us - changed >= g_opt.bounce_us) return contact;
  uint64_t phase = (g_us - changed) * 7 / g_opt.bounce_us; /* 7 levels: new, old, new, ... */
  return phase % 2 == 0 ? contact : !contact;
}

/* The glitch of ``at_ms`` (glitch_us long) is on now. */
static bool glitch(uint32_t at_ms) {
  return at_ms != UINT32_MAX && elapsedMs(at_ms) && g_us - g_t0 < 1000ull * at_ms + g_opt.glitch_us;
}

int digitalRead(uint8_t pin) {
  if (pin >= PIN_LIMIT_LOW_0 && pin <= PIN_LIMIT_LOW_2) {
    int k = pin - PIN_LIMIT_LOW_0;
    bool hit = bouncing(g_pos[k] <= 0, g_low_change[k]) || (k == 0 && glitch(g_opt.low_glitch_ms));
    return (k == g_opt.low_broken || hit) ? HIGH : LOW;
  }
  if (pin >= PIN_LIMIT_HIGH_0 && pin <= PIN_LIMIT_HIGH_2) {
    int k = pin - PIN_LIMIT_HIGH_0;
    bool hit = bouncing(g_pos[k] >= kUpperSwitchSteps, g_high_change[k]);
    return (k == g_opt.high_stuck || hit) ? HIGH : LOW;
  }
  if (pin == PIN_ESTOP) return g_estop_level;
  return LOW;
}

/* ---- main (cores/arduino/main.cpp order: watchdogSetup, init, setup, loop for ever) ---- */
static void parseOption(const char *arg) {
  const char *eq = strchr(arg, '=');
  if (!eq) return;
  std::string key(arg, eq - arg);
  const char *v = eq + 1;
  long n = strtol(v, nullptr, 0);
  if (key == "trace") g_trace = fopen(v, "w");
  else if (key == "unplug_ms") g_opt.unplug_ms = (uint32_t)n;
  else if (key == "in_stall_ms") g_opt.in_stall_ms = (uint32_t)n;
  else if (key == "in_stall_for_ms") g_opt.in_stall_for_ms = (uint32_t)n;
  else if (key == "preempt_dir") g_opt.preempt_dir = n != 0;
  else if (key == "jerk_ms") g_opt.jerk_ms = (uint32_t)n;
  else if (key == "low_broken") g_opt.low_broken = (int)n;
  else if (key == "high_stuck") g_opt.high_stuck = (int)n;
  else if (key == "imu_from_ms") g_opt.imu_from_ms = (uint32_t)n;
  else if (key == "imu_who") g_opt.imu_who = (int)n;
  else if (key == "estop_ms") g_opt.estop_ms = (uint32_t)n;
  else if (key == "estop_release_ms") g_opt.estop_release_ms = (uint32_t)n;
  else if (key == "bounce_us") g_opt.bounce_us = (uint32_t)n;
  else if (key == "glitch_us") g_opt.glitch_us = (uint32_t)n;
  else if (key == "estop_glitch_ms") g_opt.estop_glitch_ms = (uint32_t)n;
  else if (key == "low_glitch_ms") g_opt.low_glitch_ms = (uint32_t)n;
  else if (key == "i2c_stuck_ms") g_opt.i2c_stuck_ms = (uint32_t)n;
  else if (key == "i2c_wait_us") g_opt.i2c_wait_us = (uint32_t)n;
}

static void readChunks() {
  uint8_t hdr[6];
  while (fread(hdr, 1, 6, stdin) == 6) {
    Chunk c;
    c.t_ms = hdr[0] | (hdr[1] << 8) | (hdr[2] << 16) | ((uint32_t)hdr[3] << 24);
    c.data.resize(hdr[4] | (hdr[5] << 8));
    if (fread(c.data.data(), 1, c.data.size(), stdin) != c.data.size()) break;
    g_chunks.push_back(c);
  }
}

/* jerk_ms: flip axis 0's planned velocity so the control step reverses it at speed. */
static void jerk(uint64_t &next) {
  static float v = 0.148f;
  if (!g_opt.jerk_ms || g_us < next) return;
  axes[0].vel = v;
  v = -v;
  next += 1000ull * g_opt.jerk_ms;
}

static void runLoop() {
  uint64_t next_loop = g_us, next_jerk = g_us;
  for (;;) {
    advanceTo(next_loop);
    deliverRx();
    jerk(next_jerk);
    loop();
    next_loop = next_loop + kLoopUs > g_us ? next_loop + kLoopUs : g_us;
  }
}

int main(int argc, char **argv) {
  int ms = argc > 1 ? atoi(argv[1]) : 100;
  for (int i = 2; i < argc; ++i) parseOption(argv[i]);
  readChunks();
  mpuPowerOn();
  try {
    watchdogSetup();
    setup();
    g_t0 = g_us;
    g_end = g_t0 + 1000ull * ms;
    scheduleEstop();
    runLoop();
  } catch (const WatchdogReset &) {
  } catch (const EndOfRun &) {
  }
  fwrite(g_tx.data(), 1, g_tx.size(), stdout);
  for (int k = 0; k < 3; ++k) {
    fprintf(stderr, "count %d %ld\npos %d %ld\n", k, (long)step_count[k], k, (long)g_pos[k]);
  }
  fprintf(stderr, "wdt_max_gap_us %llu\nt0_us %llu\n", (unsigned long long)g_wdt_max_gap,
          (unsigned long long)g_t0);
  fprintf(stderr, "driver_enable_level %u\n", g_pin[PIN_DRIVER_ENABLE]);
  if (g_trace) fclose(g_trace);
  return 0;
}
