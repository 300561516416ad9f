# Host build and tests of the bridge firmware.
#   make test   1. test_adis_frame: adis_frame.c against ../../tests/vectors/adis_frames.json
#               2. test_sketch: adis_bridge.ino itself, compiled with host stand-ins for the
#                  Arduino core (host/), driven against a simulated ADIS16354 SPI slave
#   make avr    the sketch for an Arduino Uno/Nano (ATmega328P, 16 MHz) against Debian's
#               arduino-core-avr, with avr-gcc; prints flash and RAM use (avr-size)
#   make sim    the simavr harness (sim/adis_sim.c) that runs that .elf against a simulated
#               ADIS16354; tests/test_firmware_avr.py drives it
CC ?= gcc
CXX ?= g++
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
CXXFLAGS ?= -std=c++11 -O2 -Wall -Wextra -Werror
VECTORS ?= ../../tests/vectors/adis_frames.json
BUILD ?= $(CURDIR)/build

.PHONY: test clean avr sim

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

# --- the same sketch for the MCU --------------------------------------------------------------
# Board: the Uno/Nano entry of the core's boards.txt (build.mcu, build.f_cpu, build.variant);
# flags: the core's platform.txt, without LTO (avr-gcc 5.4 of Debian builds without the plugin
# the Arduino IDE's toolchain has) but with section garbage collection, which does most of it.
ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
MCU ?= atmega328p
F_CPU ?= 16000000L
AVR_CC ?= avr-gcc
AVR_CXX ?= avr-g++
AVR_SIZE ?= avr-size
AVR_BUILD := $(BUILD)/avr
AVR_CORE := $(ARDUINO_AVR)/cores/arduino
AVR_SPI := $(ARDUINO_AVR)/libraries/SPI/src
AVR_DEFS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR
AVR_INC := -I$(AVR_CORE) -I$(ARDUINO_AVR)/variants/standard -I$(AVR_SPI) -I$(CURDIR)
AVR_COMMON := -g -Os -Wall -Wextra -ffunction-sections -fdata-sections -MMD $(AVR_DEFS) $(AVR_INC)
AVR_CFLAGS := -std=gnu11 $(AVR_COMMON)
AVR_CXXFLAGS := -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fpermissive $(AVR_COMMON)
# the core files the sketch pulls in (the linker drops what it does not use). Not
# HardwareSerial*.cpp/Print/Stream: on the ATmega328P the sketch has its own USART0 interrupt
# handlers, and HardwareSerial0.cpp's would clash with them (in the Arduino IDE the core is an
# archive, and that member is not linked unless Serial is used)
AVR_CORE_C := hooks.c wiring.c wiring_digital.c WInterrupts.c
AVR_CORE_CXX := main.cpp abi.cpp new.cpp
AVR_OBJS := $(AVR_BUILD)/sketch.o $(AVR_BUILD)/adis_frame.o $(AVR_BUILD)/SPI.o \
	$(AVR_CORE_C:%.c=$(AVR_BUILD)/core/%.o) $(AVR_CORE_CXX:%.cpp=$(AVR_BUILD)/core/%.o)
AVR_ELF := $(AVR_BUILD)/adis_bridge.elf

$(AVR_BUILD)/sketch.o: adis_bridge.ino adis_frame.h
	@mkdir -p $(@D)
	$(AVR_CXX) $(AVR_CXXFLAGS) -Werror -x c++ -c -o $@ adis_bridge.ino

$(AVR_BUILD)/adis_frame.o: adis_frame.c adis_frame.h
	@mkdir -p $(@D)
	$(AVR_CC) $(AVR_CFLAGS) -Werror -c -o $@ adis_frame.c

$(AVR_BUILD)/SPI.o: $(AVR_SPI)/SPI.cpp
	@mkdir -p $(@D)
	$(AVR_CXX) $(AVR_CXXFLAGS) -c -o $@ $<

$(AVR_BUILD)/core/%.o: $(AVR_CORE)/%.c
	@mkdir -p $(@D)
	$(AVR_CC) $(AVR_CFLAGS) -c -o $@ $<

$(AVR_BUILD)/core/%.o: $(AVR_CORE)/%.cpp
	@mkdir -p $(@D)
	$(AVR_CXX) $(AVR_CXXFLAGS) -c -o $@ $<

$(AVR_ELF): $(AVR_OBJS)
	$(AVR_CC) -mmcu=$(MCU) -Os -Wl,--gc-sections -o $@ $(AVR_OBJS) -lm

# flash = .text + .data (the initial values live in flash too); RAM = .data + .bss, before the
# stack, the Serial buffers included (they are static)
avr: $(AVR_ELF)
	@$(AVR_SIZE) $(AVR_ELF)
	@$(AVR_SIZE) -A $(AVR_ELF) | awk '$$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} \
		END{printf "adis_bridge.elf ($(MCU) @ $(F_CPU) Hz): flash %d of 32768 bytes, RAM %d of 2048 bytes\n", t+d, d+b}'

-include $(AVR_OBJS:.o=.d)

# --- the simavr harness (libsimavr-dev) ----------------------------------------------------------
SIM := $(BUILD)/adis_sim
SIM_CFLAGS ?= -std=gnu99 -O2 -Wall -Wextra -Werror
# (not pkg-config: Debian's simavr.pc requires a libelf.pc that only libelf-dev installs, and
# the shared libsimavr brings its libelf along by itself)
SIMAVR_INC ?= /usr/include/simavr
$(SIM): sim/adis_sim.c
	@mkdir -p $(@D)
	$(CC) $(SIM_CFLAGS) -I$(SIMAVR_INC) -o $@ sim/adis_sim.c -lsimavr

sim: $(SIM) $(AVR_ELF)

clean:
	rm -rf $(BUILD)
