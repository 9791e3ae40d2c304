/* Minimal host stand-in for the Arduino core, only to compile and run bench_due.ino in tests. */
#pragma once
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1
#define INPUT_PULLUP 2

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
int digitalRead(uint8_t pin);
uint32_t millis();
uint32_t micros();
void delay(uint32_t ms);
void noInterrupts();
void interrupts();

struct HostSerial {
  void begin(unsigned long baud);
  int available();
  int read();
  size_t write(const uint8_t *buf, size_t n);
};
extern HostSerial SerialUSB;
extern HostSerial Serial;
