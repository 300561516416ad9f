# Host build and tests of the bridge firmware.
#   make test   1. test_adis_frame: adis_frame.c against ../../tests/vectors/adis_frames.json
#               2. test_sketch: adis_bridge.ino itself, compiled with host stand-ins for the
#                  Arduino core (host/), driven against a simulated ADIS16354 SPI slave
CC ?= gcc
CXX ?= g++
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CXXFLAGS ?= -std=c++11 -O2 -Wall -Wextra -Werror
VECTORS ?= ../../tests/vectors/adis_frames.json
BUILD ?= $(CURDIR)/build

.PHONY: test clean

$(BUILD)/test_adis_frame: test_adis_frame.c adis_frame.c adis_frame.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ test_adis_frame.c adis_frame.c

$(BUILD)/adis_frame.o: adis_frame.c adis_frame.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -c -o $@ adis_frame.c

$(BUILD)/test_sketch: host/test_sketch.cpp adis_bridge.ino host/Arduino.h host/SPI.h $(BUILD)/adis_frame.o
	$(CXX) $(CXXFLAGS) -Ihost -o $@ host/test_sketch.cpp $(BUILD)/adis_frame.o

test: $(BUILD)/test_adis_frame $(BUILD)/test_sketch
	$(BUILD)/test_adis_frame $(VECTORS)
	$(BUILD)/test_sketch

clean:
	rm -rf $(BUILD)
