# Host build and test of the bridge framing code (the Arduino sketch uses the same adis_frame.c).
#   make test   build test_adis_frame and run it on ../../tests/vectors/adis_frames.json
CC ?= gcc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
VECTORS ?= ../../tests/vectors/adis_frames.json
BUILD ?= $(CURDIR)/build

.PHONY: test clean

$(BUILD)/test_adis_frame: test_adis_frame.c adis_frame.c adis_frame.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ test_adis_frame.c adis_frame.c

test: $(BUILD)/test_adis_frame
	$(BUILD)/test_adis_frame $(VECTORS)

clean:
	rm -rf $(BUILD)
