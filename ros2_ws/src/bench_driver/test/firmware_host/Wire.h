/* Minimal host stand-in for the Arduino Wire library (an MPU9250 that reads level). */
#pragma once
#include <stdint.h>

struct HostWire {
  void begin();
  void setClock(uint32_t hz);
  void beginTransmission(uint8_t addr);
  size_t write(uint8_t b);
  uint8_t endTransmission(bool stop = true);
  uint8_t requestFrom(int addr, int n);
  int available();
  int read();
};
extern HostWire Wire;
