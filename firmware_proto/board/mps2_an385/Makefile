# The sensor-node image for the MPS2 AN385 (Cortex-M3), as QEMU's mps2-an385 runs it. Debian 12:
# apt-get install gcc-arm-none-eabi (ARDS_SETUP_EXTRAS=firmware bash scripts/setup.sh does it).
# No C library: -ffreestanding -nostdlib, libgcc for the 64-bit divisions. The node logic and
# the protocol library are firmware_proto/src/*.c unchanged.
#
#   make -C firmware_proto/board/mps2_an385 [BUILD=dir]   -> $(BUILD)/node.elf, size printed

FW       := ../..
COMMON   := ../common
BUILD    ?= ../../../build/firmware/mps2_an385
CROSS    ?= arm-none-eabi-
CC       := $(CROSS)gcc
SIZE     := $(CROSS)size
OBJCOPY  := $(CROSS)objcopy
RATE_HZ  ?= 128
NODE_ID  ?= 1
EXTRA_CFLAGS ?=   # e.g. -DFW_TEST_HANG_AFTER_S=1: a test image whose loop hangs (watchdog test)

ARCH     := -mcpu=cortex-m3 -mthumb
CFLAGS   := $(ARCH) -std=c99 -Os -g -ffreestanding -fno-builtin -fno-common \
            -ffunction-sections -fdata-sections -fno-tree-loop-distribute-patterns \
            -Wall -Wextra -Werror -Wno-unused-parameter \
            -I$(FW)/include -I$(COMMON)/include -I$(COMMON) \
            -DFW_RATE_HZ=$(RATE_HZ)u -DFW_NODE_ID=$(NODE_ID)u $(EXTRA_CFLAGS)
LDFLAGS  := $(ARCH) -nostdlib -T mps2_an385.ld -Wl,--gc-sections -Wl,-Map=$(BUILD)/node.map \
            -Wl,--print-memory-usage
SOURCES  := $(FW)/src/proto.c $(FW)/src/node.c $(COMMON)/fw_main.c $(COMMON)/waveform.c \
            $(COMMON)/libc_min.c startup.c board.c
OBJECTS  := $(patsubst %.c,$(BUILD)/obj/%.o,$(notdir $(SOURCES)))
HEADERS  := $(wildcard $(FW)/include/ards_fw/*.h $(COMMON)/*.h $(COMMON)/include/*.h *.h)

vpath %.c $(FW)/src $(COMMON) .

.PHONY: all size clean
all: $(BUILD)/node.elf size

$(BUILD)/obj/%.o: %.c $(HEADERS) Makefile | $(BUILD)/obj
	$(CC) $(CFLAGS) -c $< -o $@

$(BUILD)/node.elf: $(OBJECTS) mps2_an385.ld
	$(CC) $(LDFLAGS) $(OBJECTS) -lgcc -o $@
	$(OBJCOPY) -O binary $@ $(BUILD)/node.bin

# Flash = text + data (the initial values), RAM = data + bss + the stack (in .stack).
size: $(BUILD)/node.elf
	@$(SIZE) -A $< | awk '$$1==".text"||$$1==".ARM.exidx"||$$1==".data"||$$1==".bss"||$$1==".stack"'
	@$(SIZE) -B $<

$(BUILD)/obj:
	mkdir -p $@

clean:
	rm -rf $(BUILD)
