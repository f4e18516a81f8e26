# Reference firmware for an ATmega2560 (Arduino Mega 2560): `make` builds BUILD/rotpend_fw.hex.
# Configuration (must match the host's driver section): CHANNELS, COUNTER_BITS, SAMPLE_HZ,
# WATCHDOG_MS, SETPOINT_MODE (0 current, 1 duty), CURRENT_FULL_SCALE_MA.
BUILD ?= ../build/firmware
MCU ?= atmega2560
F_CPU ?= 16000000
CHANNELS ?= 2
COUNTER_BITS ?= 16
SAMPLE_HZ ?= 500
WATCHDOG_MS ?= 100
SETPOINT_MODE ?= 0
CURRENT_FULL_SCALE_MA ?= 10000
NAME ?= rotpend_fw

CC := avr-gcc
OBJCOPY := avr-objcopy
SIZE := avr-size
DEFS := -DF_CPU=$(F_CPU)ul -DRP_CHANNELS=$(CHANNELS) -DRP_COUNTER_BITS=$(COUNTER_BITS) \
  -DRP_SAMPLE_HZ=$(SAMPLE_HZ) -DRP_WATCHDOG_MS=$(WATCHDOG_MS) \
  -DRP_SETPOINT_MODE=$(SETPOINT_MODE) -DRP_CURRENT_FULL_SCALE_MA=$(CURRENT_FULL_SCALE_MA)
CFLAGS := -std=c99 -O2 -g -Wall -Wextra -Werror -mmcu=$(MCU) $(DEFS) -Isrc -Iboard \
  -ffunction-sections -fdata-sections
LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections
SOURCES := board/mega2560.c src/rp_proto.c src/rp_device.c
HEADERS := board/rp_config.h src/rp_proto.h src/rp_device.h

.PHONY: all clean FORCE
all: $(BUILD)/$(NAME).hex

# The configuration is a prerequisite: a changed define rebuilds.
$(BUILD)/$(NAME).cfg: FORCE
	mkdir -p $(BUILD)
	echo '$(DEFS)' | cmp -s - $@ || echo '$(DEFS)' > $@

$(BUILD)/$(NAME).elf: $(SOURCES) $(HEADERS) Makefile $(BUILD)/$(NAME).cfg
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ $(SOURCES)
	$(SIZE) $@

$(BUILD)/$(NAME).hex: $(BUILD)/$(NAME).elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

clean:
	rm -rf $(BUILD)
