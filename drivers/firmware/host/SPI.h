/* Host stand-in for the Arduino SPI library (see Arduino.h). */
#ifndef HOST_SPI_H
#define HOST_SPI_H
#include <stdint.h>

#define SPI_MODE3 3

class SPISettings {
public:
    SPISettings(uint32_t clock, uint8_t order, uint8_t mode) : clock(clock), order(order), mode(mode) {}
    uint32_t clock;
    uint8_t order, mode;
};

class SPIClass {
public:
    void begin();
    void beginTransaction(SPISettings s);
    void endTransaction();
    uint16_t transfer16(uint16_t out);
};
extern SPIClass SPI;
#endif
