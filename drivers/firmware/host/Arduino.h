/* Host stand-in for the parts of the Arduino core adis_bridge.ino uses, so that `make test` can
 * compile the sketch with g++ and drive it against a simulated ADIS16354 (test_sketch.cpp). */
#ifndef HOST_ARDUINO_H
#define HOST_ARDUINO_H
#include <stddef.h>
#include <stdint.h>

#define LOW 0
#define HIGH 1
#define INPUT 0
#define OUTPUT 1
#define RISING 3
#define MSBFIRST 1

uint32_t micros();
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
void delayMicroseconds(unsigned int us);
int digitalPinToInterrupt(int pin);
void attachInterrupt(int irq, void (*isr)(), int mode);
void noInterrupts();
void interrupts();

class HardwareSerial {
public:
    void begin(unsigned long baud);
    int available();
    int read();
    size_t write(const uint8_t *data, size_t n);
};
extern HardwareSerial Serial;
#endif
