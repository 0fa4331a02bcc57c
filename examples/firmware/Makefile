# Build the firmware skeleton for a Cortex-M4F around a single-precision export.
#   make CONTROLLER=<folder of usmc synthesize --precision single --out>
CONTROLLER ?= ../../build/m4f
CC = arm-none-eabi-gcc
CFLAGS = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2 -std=c99 -Wall -Wextra \
         -Wdouble-promotion -Wfloat-conversion -Werror -ffp-contract=off -fno-math-errno \
         -ffunction-sections -fdata-sections -I$(CONTROLLER)
LDFLAGS = -nostartfiles -T board.ld -Wl,--gc-sections

firmware.elf: main.c vectors.c board.ld $(CONTROLLER)/controller.c $(CONTROLLER)/controller.h
	$(CC) $(CFLAGS) $(LDFLAGS) main.c vectors.c $(CONTROLLER)/controller.c -lm -lc -lgcc -o $@
	arm-none-eabi-size $@

clean:
	rm -f firmware.elf
