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
# the flags live in cflags.txt files, which meson.build (the package's build) reads too (each
# library's rule names its file: a missing one stops the build; a --firmware-rev export has no sim/)
CFLAGS_FW   := $(shell cat firmware/bsp/host/cflags.txt 2>/dev/null) -fPIC -Ifirmware/src -Ifirmware/bsp/host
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
CFLAGS_SIM  := $(shell cat sim/native/cflags.txt 2>/dev/null) -fPIC -Isim/native -Ifirmware/src
# Each library carries the hash of its sources (core/source_hash.py): one older than them is
# refused when it loads. The hashed files: every .c/.h of its folders and its cflags.txt.
# A --firmware-rev export holds the Makefile and firmware/ only: its library carries no hash
# (the build is told apart by its revision's tree hash instead).
HASH_TOOL   := $(wildcard core/source_hash.py)
FW_HASH     := $(if $(HASH_TOOL),$(BUILD)/host/fw_source_hash.c)
SIM_HASH    := $(if $(HASH_TOOL),$(BUILD)/sim/engine_source_hash.c)
# The package's own build (meson.build), where the editable install of make venv keeps it
MESON_BUILD := $(VENV)/meson

.PHONY: FORCE all venv lib package-lib firmware pil test test-sanitized sim bench clean help browser

all: lib

help:
	@echo "make sim       walk the default robot, print the gait report, write runs/<time>/"
	@echo "make firmware  build the PIC16F877 image and print its resource report"
	@echo "make pil       build the gpsim shim that runs the PIC image in the loop (--target pic)"
	@echo "make test      everything: set-up, libraries, PIC image, pytest"
	@echo "make test-sanitized  the whole pytest suite on the ASan/UBSan engine and firmware library"
	@echo "make bench     simulation speed against bare pymunk; the studies' pool against Dask"

venv: $(VENV)/.installed

# .venv with maxloop installed editable (meson-python: its C rebuilt on import when changed)
$(VENV)/.installed: pyproject.toml meson.build constraints.txt tools/bootstrap_venv.sh
	PYTHON=$(PYTHON) tools/bootstrap_venv.sh
	@touch $@

# the package's libraries (maxloop/firmware/libmaxloop.so, maxloop/sim/native/libmaxloop_sim.so)
# and, in build/, the sanitizer builds and the plain ones that --firmware-rev and tests use
lib: package-lib $(LIB) $(LIB_SAN) $(SIM_LIB) $(SIM_LIB_SAN)

# reconfigure first: meson lists the .c files of a folder when it configures (meson.build)
# (with the venv's meson and ninja, the ones the editable install rebuilds with)
package-lib: venv
	PATH="$(abspath $(VENV))/bin:$$PATH" ninja -C $(MESON_BUILD) reconfigure >/dev/null
	PATH="$(abspath $(VENV))/bin:$$PATH" ninja -C $(MESON_BUILD)

# always run (make does not see a source removed); rewritten, and so relinked, only on a change
ifneq ($(HASH_TOOL),)
$(FW_HASH): FORCE
	@$(PYTHON) core/source_hash.py --write firmware . $@ --if-changed

$(SIM_HASH): FORCE
	@$(PYTHON) core/source_hash.py --write engine . $@ --if-changed
endif

FORCE:

$(SIM_LIB): $(SIM_SRC) $(SIM_HDR) $(SIM_HASH) firmware/src/signals.h sim/native/cflags.txt Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_SIM) -shared -o $@ $(SIM_SRC) $(SIM_HASH) -lm

$(SIM_LIB_SAN): $(SIM_SRC) $(SIM_HDR) $(SIM_HASH) firmware/src/signals.h sim/native/cflags.txt Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_SIM) $(SAN_FLAGS) -O1 -shared -o $@ $(SIM_SRC) $(SIM_HASH) -lm

$(LIB): $(FW_SRC) $(FW_HDR) $(HOST_BSP) $(HOST_HDR) $(FW_HASH) firmware/bsp/host/cflags.txt Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_FW) -shared -o $@ $(FW_SRC) $(HOST_BSP) $(FW_HASH)

$(LIB_SAN): $(FW_SRC) $(FW_HDR) $(HOST_BSP) $(HOST_HDR) $(FW_HASH) firmware/bsp/host/cflags.txt Makefile
	@mkdir -p $(dir $@)
	gcc $(CFLAGS_FW) $(SAN_FLAGS) -O1 -shared -o $@ $(FW_SRC) $(HOST_BSP) $(FW_HASH)

firmware: venv
	tools/pic/build_firmware.sh

# The processor-in-the-loop shim: gpsim's library driven from Python (docs/pic.md, PIL).
pil: $(PIL_LIB)

$(PIL_LIB): host/pil/pil_shim.cc host/pil/pil_shim.h host/pil/build.sh tools/pic/setup_toolchain.sh
	host/pil/build.sh

# The BLAS-sensitive tests again under each OpenBLAS kernel: the fit's (the only ones whose
# verdict changed with the kernel when the suite was run under each; README "The same
# results on every machine"). A kernel this CPU cannot run (SkylakeX needs AVX-512) is left
# out with a line that says so, and Sandybridge, which adds in another order than Haswell and
# Zen (these two add alike), runs in its place; the fit's multi-fit tests are in the main run.
BLAS_KERNELS := Haswell SkylakeX Zen
BLAS_STAND_IN := Sandybridge
BLAS_TESTS   := tests/test_fit.py
# its tests that go through BLAS: the least-squares units, the identifiability, the default
# set's screening, the recovery
BLAS_SELECT  := levenberg or not_determined or identifiability or leaves_out or simulated_log_was_made

test: venv lib firmware pil browser
	$(VPY) -m pytest -n 2 -q
	@for k in $(BLAS_KERNELS); do \
	  if ! (OPENBLAS_CORETYPE=$$k $(VPY) -c "import numpy as n; n.ones((300, 300)) @ n.ones((300, 300))") >/dev/null 2>&1; then \
	    echo "BLAS kernel $$k: this CPU cannot run it; $(BLAS_STAND_IN) in its place"; \
	    k=$(BLAS_STAND_IN); fi; \
	  echo "BLAS kernel $$k: $(BLAS_TESTS)"; \
	  OPENBLAS_CORETYPE=$$k $(VPY) -m pytest -n 2 -q -p no:cacheprovider \
	    -k "$(BLAS_SELECT)" $(BLAS_TESTS) || exit 1; \
	done
	$(MAKE) --no-print-directory test-sanitized SAN_TESTS="$(SAN_QUICK_TESTS)" SAN_LOG=$(BUILD)/test-sanitized-quick.log

# The whole suite again with the engine and the host firmware library replaced by their
# ASan/UBSan builds (README "Tests"; docs/architecture.md): the sanitizers' runtime preloaded
# into every process of the run, CPython's leaks not reported (it frees nothing at exit by
# design), the first UBSan report fatal, and every Python buffer from malloc so that ASan
# guards the ones handed to C. The two tests that re-run part of the suite sanitized in a child
# are that run's subset: left out here. The log's sanitizer reports fail the target too (one
# in a child process a test started and checked less strictly would not).
SAN_RUNTIME  = $(shell gcc -print-file-name=libasan.so):$(shell gcc -print-file-name=libubsan.so)
SAN_ENV      = LD_PRELOAD=$(SAN_RUNTIME) MAXLOOP_NATIVE_SANITIZED=1 MAXLOOP_FW_SANITIZED=1 \
               ASAN_OPTIONS=detect_leaks=0:abort_on_error=0:exitcode=86 \
               UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:exitcode=87 PYTHONMALLOC=malloc
SAN_LOG      := $(BUILD)/test-sanitized.log
# also left out: the check that a process mapped only the sanitized engine, which holds in the
# fresh child of tests/test_loop_native.py's re-run, not in a worker shared with other tests
SAN_SELECT   ?= not passes_on_the_sanitized_build and not the_loaded_library_is_the_one_asked_for
# Left out, as they load neither sanitized library: the installed package's tests (a wheel in
# a fresh venv has no build/ and so no sanitized builds: they failed on the missing library)
# and the report page's (Chromium under the preloaded runtime hung: 4 failed, its processes left)
SAN_IGNORE   := --ignore=tests/test_install.py --ignore=tests/test_report_html.py
# make test's own sanitized step (the whole run is too long for it: README "Tests"): the
# engine's parts that tests/test_loop_native.py's sanitized re-run does not walk (the faults,
# the dissipation and gas accounts, the PIC image behind the firmware pointers), the host
# library under each
SAN_QUICK_TESTS := tests/test_loop_faults.py tests/test_plant_dissipation.py tests/test_gas_walk.py \
                   tests/test_pic_engine.py

test-sanitized: venv lib firmware pil browser
	@mkdir -p $(BUILD)
	{ $(SAN_ENV) $(VPY) -m pytest -n 2 -q -p no:cacheprovider -k "$(SAN_SELECT)" $(SAN_IGNORE) $(SAN_TESTS) 2>&1; \
	  echo $$? > $(SAN_LOG).rc; } | tee $(SAN_LOG)
	@test "$$(cat $(SAN_LOG).rc)" = 0 || { echo "make test-sanitized: pytest failed ($(SAN_LOG))"; exit 1; }
	@! grep -n -E "ERROR: AddressSanitizer|runtime error:" $(SAN_LOG) || \
	  { echo "make test-sanitized: a sanitizer report in $(SAN_LOG) (above)"; exit 1; }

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
