# omnifleet STM32F103C8 motor-controller firmware.
#   make            cross-build build/firmware.elf/.bin/.hex with arm-none-eabi-gcc and print its size
#   make test       build and run the host unit tests of the logic (src/logic) with the machine's gcc
#   make host-lib   build/host/libomnifleet_logic.so: the logic for the host (the simulated MCU loads it);
#                   DEFINES=-DCMD_WATCHDOG_TIMEOUT_MS=300 BUILD=build/wd300 builds a variant elsewhere
#   make fuzz       build/host/fuzz: the logic under AddressSanitizer + UBSan against generated inputs
#                   (make test runs FUZZ_INPUTS of them and replays test/corpus/)
#   make flash      write build/firmware.bin with st-flash (ST-Link); see README.md for stm32flash
#   make clean
CROSS ?= arm-none-eabi-
CC_ARM = $(CROSS)gcc
OBJCOPY = $(CROSS)objcopy
SIZE = $(CROSS)size
HOSTCC ?= gcc
BUILD = build
FLASH_BYTES = 65536
RAM_BYTES = 20480

LOGIC_SRC = $(wildcard src/logic/*.c)
HW_SRC = $(wildcard src/hw/*.c)
HEADERS = $(wildcard src/logic/*.h) $(wildcard src/hw/*.h)

ARM_FLAGS = -mcpu=cortex-m3 -mthumb -Os -g -std=c11 -Wall -Wextra -Werror -ffunction-sections -fdata-sections \
            -Isrc/logic -Isrc/hw
ARM_LDFLAGS = -T stm32f103c8.ld -nostartfiles --specs=nano.specs --specs=nosys.specs -Wl,--gc-sections \
              -Wl,-Map=$(BUILD)/firmware.map
HOST_FLAGS = -std=c11 -O1 -g -Wall -Wextra -Werror -Isrc/logic $(HOST_SANITIZE)
HOST_SANITIZE ?= -fsanitize=address,undefined -fno-sanitize-recover=all
DEFINES ?=
# The host library: the same logic sources, position-independent, no sanitizer (it is loaded into
# Python), plus host/host_access.c (sizes and field readers for a foreign caller).
HOST_LIB = $(BUILD)/host/libomnifleet_logic.so
HOST_LIB_FLAGS = -std=c11 -O2 -g -Wall -Wextra -Werror -fPIC -shared -Isrc/logic $(DEFINES)

FUZZ_INPUTS ?= 20000
CORPUS = $(wildcard test/corpus/*.bin)

.PHONY: all test flash clean size host-lib fuzz

all: $(BUILD)/firmware.bin $(BUILD)/firmware.hex size

$(BUILD)/firmware.elf: $(LOGIC_SRC) $(HW_SRC) $(HEADERS) stm32f103c8.ld Makefile
	@mkdir -p $(BUILD)
	$(CC_ARM) $(ARM_FLAGS) $(LOGIC_SRC) $(HW_SRC) $(ARM_LDFLAGS) -o $@ -lm

$(BUILD)/firmware.bin: $(BUILD)/firmware.elf
	$(OBJCOPY) -O binary $< $@

$(BUILD)/firmware.hex: $(BUILD)/firmware.elf
	$(OBJCOPY) -O ihex $< $@

size: $(BUILD)/firmware.elf
	@$(SIZE) $<
	@$(SIZE) $< | awk 'NR == 2 { flash = $$1 + $$2; ram = $$2 + $$3; \
	  printf "flash %d / %d bytes (%.1f %%), RAM %d / %d bytes (%.1f %%) + 2 KB stack\n", \
	  flash, $(FLASH_BYTES), 100 * flash / $(FLASH_BYTES), ram, $(RAM_BYTES), 100 * ram / $(RAM_BYTES); \
	  if (flash > $(FLASH_BYTES) || ram + 2048 > $(RAM_BYTES)) { print "firmware does not fit"; exit 1 } }'

$(BUILD)/host/tests: $(LOGIC_SRC) test/test_main.c $(wildcard src/logic/*.h) Makefile
	@mkdir -p $(BUILD)/host
	$(HOSTCC) $(HOST_FLAGS) $(LOGIC_SRC) test/test_main.c -lm -o $@

$(HOST_LIB): $(LOGIC_SRC) host/host_access.c $(wildcard src/logic/*.h) Makefile
	@mkdir -p $(BUILD)/host
	$(HOSTCC) $(HOST_LIB_FLAGS) $(LOGIC_SRC) host/host_access.c -lm -o $@

host-lib: $(HOST_LIB)

$(BUILD)/host/fuzz: $(LOGIC_SRC) test/fuzz.c $(wildcard src/logic/*.h) Makefile
	@mkdir -p $(BUILD)/host
	$(HOSTCC) $(HOST_FLAGS) $(DEFINES) $(LOGIC_SRC) test/fuzz.c -lm -o $@

fuzz: $(BUILD)/host/fuzz

test: $(BUILD)/host/tests $(BUILD)/host/fuzz
	$(abspath $(BUILD))/host/tests test/vectors.txt
	$(abspath $(BUILD))/host/fuzz -n $(FUZZ_INPUTS) -s 1
	$(if $(CORPUS),$(abspath $(BUILD))/host/fuzz $(CORPUS))

flash: $(BUILD)/firmware.bin
	st-flash --reset write $< 0x08000000

clean:
	rm -rf $(BUILD)
