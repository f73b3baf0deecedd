# Firmware of the seed 000 rig (Arduino Mega 2560, ATmega2560 at 16 MHz), bare-metal avr-libc.
#   make                      build $(BUILD)/maglev-rig.elf and .hex (BUILD defaults to build/firmware
#                             at the top of the repository, which git ignores)
#   make size-check           build, print avr-size -C, fail if flash > 256 KiB or RAM > 8 KiB
#   make flash PORT=/dev/ttyACM0   upload through the Mega's bootloader (avrdude, wiring protocol)
# The CTest test firmware_build runs `make size-check BUILD=<build tree>/firmware`.
MCU      := atmega2560
F_CPU    := 16000000UL
HERE     := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
PROTOCOL := $(HERE)../protocol
BUILD    ?= $(HERE)../../build/firmware
PORT     ?= /dev/ttyACM0

CC      := avr-gcc
OBJCOPY := avr-objcopy
SIZE    := avr-size

CFLAGS  := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 -g \
           -Wall -Wextra -Wpedantic -Wconversion -Werror -Wstrict-prototypes -Wshadow \
           -ffunction-sections -fdata-sections -fshort-enums \
           -I$(HERE) -I$(PROTOCOL)
LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections
LDLIBS  := -lm

SOURCES := $(HERE)main.c $(HERE)rig_logic.c $(PROTOCOL)/rig_protocol.c
OBJECTS := $(addprefix $(BUILD)/,$(notdir $(SOURCES:.c=.o)))
HEADERS := $(HERE)config.h $(HERE)rig_logic.h $(PROTOCOL)/rig_protocol.h

FLASH_MAX := 262144
RAM_MAX   := 8192

.PHONY: all size-check flash clean

all: $(BUILD)/maglev-rig.hex

$(BUILD)/%.o: $(HERE)%.c $(HEADERS) | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/%.o: $(PROTOCOL)/%.c $(HEADERS) | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/maglev-rig.elf: $(OBJECTS)
	$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@

$(BUILD)/maglev-rig.hex: $(BUILD)/maglev-rig.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD):
	mkdir -p $@

# flash = .text + .data (the initial values of .data live in flash); RAM = .data + .bss
# (static RAM; the stack comes on top: rig_decoder_feed and rig_encode use ~250 bytes of it)
size-check: $(BUILD)/maglev-rig.hex
	$(SIZE) -C --mcu=$(MCU) $(BUILD)/maglev-rig.elf
	@$(SIZE) -A $(BUILD)/maglev-rig.elf | awk -v fmax=$(FLASH_MAX) -v rmax=$(RAM_MAX) ' \
	  $$1 == ".text" { text = $$2 } $$1 == ".data" { data = $$2 } $$1 == ".bss" { bss = $$2 } \
	  END { flash = text + data; ram = data + bss; \
	        printf "firmware: flash %d of %d bytes, RAM %d of %d bytes\n", flash, fmax, ram, rmax; \
	        if (text == 0) { print "firmware: no .text section?"; exit 1 } \
	        if (flash > fmax || ram > rmax) { print "firmware: too big"; exit 1 } }'

flash: $(BUILD)/maglev-rig.hex
	avrdude -p m2560 -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -f $(OBJECTS) $(BUILD)/maglev-rig.elf $(BUILD)/maglev-rig.hex
