# maxloop — firmware-in-the-loop testbed for the walking robot Max.
# Every user-facing target does its own set-up on a fresh machine.

PYTHON      ?= python3
VENV        := .venv
VPY         := $(VENV)/bin/python
BUILD       := build
export MAXLOOP_CACHE ?= $(HOME)/.cache/maxloop

# ---- firmware sources shared by every target -------------------------------
FW_SRC      := $(wildcard firmware/src/*.c)
FW_HDR      := $(wildcard firmware/src/*.h)
HOST_BSP    := $(wildcard firmware/bsp/host/*.c)
HOST_HDR    := $(wildcard firmware/bsp/host/*.h)
CFLAGS_FW   := -std=c99 -Wall -Wextra -Werror -pedantic -O2 -fPIC \
               -Ifirmware/src -Ifirmware/bsp/host
SAN_FLAGS   := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all

LIB         := $(BUILD)/host/libmaxloop.so
LIB_SAN     := $(BUILD)/host/libmaxloop_san.so
PIL_LIB     := $(BUILD)/pil/libmaxloop_pil.so
# the co-simulation's hot loop in C (sim/native/, sim/loop/native.py): no contraction of
# a * b + c into one rounding, so that it computes what the Python loop computes, to the bit
SIM_SRC     := $(wildcard sim/native/*.c)
SIM_HDR     := $(wildcard sim/native/*.h)
SIM_LIB     := $(BUILD)/sim/libmaxloop_sim.so
SIM_LIB_SAN := $(BUILD)/sim/libmaxloop_sim_san.so
CFLAGS_SIM  := -std=c99 -Wall -Wextra -Werror -pedantic -O2 -fPIC -ffp-contract=off \
               -Isim/native -Ifirmware/src

.PHONY: all venv lib firmware pil test sim bench clean help browser

all: lib

help:
	@echo "make sim       walk the default robot, print the gait report, write runs/<time>/"
	@echo "make firmware  build the PIC16F877 image and print its resource report"
	@echo "make pil       build the gpsim shim that runs the PIC image in the loop (--target pic)"
	@echo "make test      everything: set-up, libraries, PIC image, pytest"
	@echo "make bench     simulation speed against bare pymunk; the studies' pool against Dask"

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml constraints.txt tools/bootstrap_venv.sh
	PYTHON=$(PYTHON) tools/bootstrap_venv.sh
	@touch $@

lib: $(LIB) $(LIB_SAN) $(SIM_LIB) $(SIM_LIB_SAN)

$(SIM_LIB): $(SIM_SRC) $(SIM_HDR) firmware/src/signals.h Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_SIM) -shared -o $@ $(SIM_SRC) -lm

$(SIM_LIB_SAN): $(SIM_SRC) $(SIM_HDR) firmware/src/signals.h Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_SIM) $(SAN_FLAGS) -O1 -shared -o $@ $(SIM_SRC) -lm

$(LIB): $(FW_SRC) $(FW_HDR) $(HOST_BSP) $(HOST_HDR) Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_FW) -shared -o $@ $(FW_SRC) $(HOST_BSP)

$(LIB_SAN): $(FW_SRC) $(FW_HDR) $(HOST_BSP) $(HOST_HDR) Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_FW) $(SAN_FLAGS) -O1 -shared -o $@ $(FW_SRC) $(HOST_BSP)

firmware: venv
	tools/pic/build_firmware.sh

# The processor-in-the-loop shim: gpsim's library driven from Python (docs/pic.md, PIL).
pil: $(PIL_LIB)

$(PIL_LIB): host/pil/pil_shim.cc host/pil/pil_shim.h host/pil/build.sh tools/pic/setup_toolchain.sh
	host/pil/build.sh

test: venv lib firmware pil browser
	$(VPY) -m pytest -n 2 -q

# headless Chromium for the report page's test (tests/test_report_html.py)
browser:
	tools/setup_browser.sh

sim: venv lib
	$(VENV)/bin/maxloop sim

bench: venv lib
	$(VPY) -m maxloop.sim.bench
	$(VPY) -m maxloop.host.bench_telemetry
	$(VPY) -m maxloop.sim.studies.bench_executor

clean:
	rm -rf $(BUILD)
