/* Minimal host stand-in for the Arduino SAM core (ArduinoCore-sam), only to compile and run
 * bench_due.ino in tests.  Signatures follow cores/arduino/{wiring.h, wiring_digital.h,
 * watchdog.h, WInterrupts.h, USB/USBAPI.h}; the behaviour is modelled in harness.cpp. */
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
/* cores/arduino/wiring_constants.h interrupt modes, variants/arduino_due_x/variant.h */
#define CHANGE 2
#define FALLING 3
#define RISING 4
#define digitalPinToInterrupt(p) ((p) < 79 ? (p) : -1)

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
int digitalRead(uint8_t pin);
uint32_t millis();
uint32_t micros();
void delay(uint32_t ms);
void noInterrupts();
/* cores/arduino/WInterrupts.h */
void attachInterrupt(uint32_t pin, void (*callback)(void), uint32_t mode);
void interrupts();

/* cores/arduino/watchdog.h */
void watchdogEnable(uint32_t timeout);
void watchdogDisable(void);
void watchdogReset(void);
void watchdogSetup(void);

/* cores/arduino/USB/USBAPI.h Serial_ (the native port, SerialUSB) */
struct HostSerial {
  void begin(uint32_t baud);
  int available(void);
  int read(void);
  size_t write(const uint8_t *buffer, size_t size);
};
extern HostSerial SerialUSB;
extern HostSerial Serial;
