/* Runs bench_due.ino on the host (tests only).  stdin: records [u32 t_ms][u16 n][n bytes],
 * little-endian, each delivered to the serial port at t_ms; argv[1] = milliseconds to run;
 * stdout = every byte the firmware wrote.  Each axis starts 2000 steps above its lower limit
 * switch (pins 22-24), which reads "triggered" at or below that point; the upper switches and
 * the e-stop never trigger; the MPU9250 (mounted chip-down) reads a level platform. */
#include <stdio.h>
#include <stdlib.h>
#include <vector>

#include "Arduino.h"
#include "Wire.h"

static uint64_t g_us = 0;
struct Chunk { uint32_t t_ms; std::vector<uint8_t> data; };
static std::vector<Chunk> g_chunks;
static size_t g_chunk = 0;
static std::vector<uint8_t> g_rx, g_tx;
static size_t g_rx_pos = 0;
static int32_t g_switch_offset = -2000;
static uint8_t g_reg = 0;
static int g_wire_left = 0;

void pinMode(uint8_t, uint8_t) {}
void digitalWrite(uint8_t, uint8_t) {}
uint32_t millis() { return (uint32_t)(g_us / 1000); }
uint32_t micros() { return (uint32_t)g_us; }
void delay(uint32_t ms) { g_us += 1000ull * ms; }
void noInterrupts() {}
void interrupts() {}
void HostSerial::begin(unsigned long) {}
int HostSerial::available() { return (int)(g_rx.size() - g_rx_pos); }
int HostSerial::read() { return g_rx_pos < g_rx.size() ? g_rx[g_rx_pos++] : -1; }
size_t HostSerial::write(const uint8_t *b, size_t n) { g_tx.insert(g_tx.end(), b, b + n); return n; }
HostSerial SerialUSB, Serial;

void HostWire::begin() {}
void HostWire::setClock(uint32_t) {}
void HostWire::beginTransmission(uint8_t) { g_wire_left = -1; }
size_t HostWire::write(uint8_t b) { if (g_wire_left == -1) { g_reg = b; g_wire_left = 0; } return 1; }
uint8_t HostWire::endTransmission(bool) { return 0; }
uint8_t HostWire::requestFrom(int, int n) { g_wire_left = n; return (uint8_t)n; }
int HostWire::available() { return g_wire_left; }
int HostWire::read() {
  uint8_t reg = g_reg++;
  --g_wire_left;
  if (reg == 0x75) return 0x71;        /* WHO_AM_I: MPU9250 */
  if (reg == 0x3F) return (uint8_t)((-8192) >> 8); /* ACCEL_ZOUT: -1 g (chip facing down) */
  if (reg == 0x40) return (uint8_t)((-8192) & 0xFF);
  return 0;
}
HostWire Wire;

#include "bench_due.ino"

/* After the sketch: the switches read its step counters. */
int digitalRead(uint8_t pin) {
  if (pin >= 22 && pin <= 24) return step_count[pin - 22] <= g_switch_offset ? HIGH : LOW;
  return LOW;
}

int main(int argc, char **argv) {
  int ms = argc > 1 ? atoi(argv[1]) : 100;
  uint8_t hdr[6];
  while (fread(hdr, 1, 6, stdin) == 6) {
    Chunk c;
    c.t_ms = hdr[0] | (hdr[1] << 8) | (hdr[2] << 16) | ((uint32_t)hdr[3] << 24);
    c.data.resize(hdr[4] | (hdr[5] << 8));
    if (fread(c.data.data(), 1, c.data.size(), stdin) != c.data.size()) break;
    g_chunks.push_back(c);
  }
  setup();
  g_us = 0;
  for (uint64_t tick = 0; tick < (uint64_t)ms * 50; ++tick) { /* 20 us = the step ISR period */
    g_us += 20;
    while (g_chunk < g_chunks.size() && g_chunks[g_chunk].t_ms <= millis()) {
      g_rx.insert(g_rx.end(), g_chunks[g_chunk].data.begin(), g_chunks[g_chunk].data.end());
      ++g_chunk;
    }
    stepTick();
    if (tick % 5 == 0) loop(); /* main loop every 100 us */
  }
  fwrite(g_tx.data(), 1, g_tx.size(), stdout);
  return 0;
}
