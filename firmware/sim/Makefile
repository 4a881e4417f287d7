# The simavr harness for the firmware tests (tests/integration/test_firmware.py builds it so).
#   make -C firmware/sim BUILD=/tmp/trotter-sim
BUILD ?= build
CFLAGS ?= -O2 -Wall -Wextra -Werror

$(BUILD)/trotter_sim: trotter_sim.c
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< -lsimavr -lsimavrparts

.PHONY: clean
clean:
	rm -rf $(BUILD)
