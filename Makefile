# SPDX-License-Identifier: Apache-2.0
# Makefile -- TBM cutterhead drive controller: host libraries, checks, tests,
# bare-metal cross images. GNU make; `make help` lists the targets.
#
# Everything builds into build/ (gitignored); the Python env is .venv/.
# Third-party code (Unity, Python packages) is fetched by `make setup`, which the
# targets that need it run on demand.

CC ?= gcc
ifeq ($(origin CC),default)
CC = gcc
endif
AR ?= ar
NM ?= nm
PYTHON ?= python3

CFLAGS_STRICT = -std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Werror
CFLAGS_OPT    = -O2 -g
INC_DIR      ?= firmware/include
CPPFLAGS_INC  = -I$(INC_DIR)
# Passed to both host builds (float and double).
HOST_DEFS    ?= -DTBM_MAX_NZ=320
# Passed to both cross builds (the maxima macros are defined in tbm/tbm_config.h;
# TBM_MAX_AGENTS must not exceed TBM_MAX_MOTORS, whose default there is 32).
CROSS_DEFS   ?= -DTBM_MAX_MOTORS=8 -DTBM_MAX_AGENTS=8 -DTBM_MAX_BLOCKS=10 -DTBM_MAX_NZ=40 -DTBM_MAX_HORIZON=400
# Extra user flags (appended), e.g. make CFLAGS=-fsanitize=address,undefined LDFLAGS=-fsanitize=address,undefined
CFLAGS       ?=
LDFLAGS      ?=

SRC_DIR        ?= firmware/src
APP_DIR        ?= firmware/app
PORT_LINUX_DIR ?= firmware/port/linux
CROSS_DIR      ?= firmware/cross
PORT_BAREMETAL_DIR ?= firmware/port/baremetal
# Linked with every port: the node loop (tbm_node.h) and what all ports share.
PORT_COMMON_DIR ?= firmware/port/common
UNIT_DIR       ?= tests/unit
PYTEST_DIR     ?= tests
BUILD          ?= build
VENV           ?= .venv
# Fixed: where tools/fetch_unity.sh puts it (independent of BUILD).
UNITY_DIR       = build/third_party/unity

CROSS_PREFIX ?= arm-none-eabi-
CROSS_CC      = $(CROSS_PREFIX)gcc
CROSS_AR      = $(CROSS_PREFIX)ar
CROSS_NM      = $(CROSS_PREFIX)nm
CROSS_SIZE    = $(CROSS_PREFIX)size
CROSS_TARGETS = cortex-m4f cortex-m7
CROSS_EXTRA_CFLAGS ?=
CROSS_CFLAGS  = $(CFLAGS_STRICT) -Os -g -ffunction-sections -fdata-sections $(CPPFLAGS_INC) $(CROSS_DEFS) $(CROSS_EXTRA_CFLAGS)
# newlib-nano without nosys.specs: any syscall (_write, _sbrk, ...) fails to link.
CROSS_LDFLAGS = --specs=nano.specs -nostartfiles -Wl,--gc-sections -L$(CROSS_DIR)
cortex-m4f_ARCH = -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
cortex-m4f_DEFS =
cortex-m4f_NUM_IRQ = 91
# A single-precision FPU: the image must link no double-precision arithmetic (soft-float helpers).
cortex-m4f_NO_DOUBLE = 1
cortex-m7_ARCH  = -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard
cortex-m7_DEFS  = -DTBM_USE_DOUBLE=1
cortex-m7_NUM_IRQ = 110

UNIT_TIMEOUT ?= 600
PYTEST_ARGS  ?=
DEMO_ARGS    ?=

SHELL      := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := all
.DELETE_ON_ERROR:
.SUFFIXES:
MAKEFLAGS += --no-builtin-rules

# ---------------------------------------------------------------------------
# Sources (wildcards: modules, apps and tests may come and go)
SRCS       := $(sort $(wildcard $(SRC_DIR)/*.c))
APP_SRCS   := $(sort $(wildcard $(APP_DIR)/*.c))
# A program's own units: firmware/app/<program>/*.c, linked into that program only.
APP_UNIT_SRCS := $(sort $(wildcard $(APP_DIR)/*/*.c))
PORT_SRCS  := $(sort $(wildcard $(PORT_LINUX_DIR)/*.c))
PORT_COMMON_SRCS := $(sort $(wildcard $(PORT_COMMON_DIR)/*.c))
UNIT_SRCS  := $(sort $(wildcard $(UNIT_DIR)/test_*.c))
UNIT_NAMES := $(patsubst $(UNIT_DIR)/%.c,%,$(UNIT_SRCS))
# Shared test code (tests/unit/*.c that are not test_*.c, e.g. the tests' linear plant), linked into every test.
UNIT_SUPPORT_NAMES := $(patsubst $(UNIT_DIR)/%.c,%,$(filter-out $(UNIT_SRCS),$(sort $(wildcard $(UNIT_DIR)/*.c))))

HOST_CFLAGS = $(CFLAGS_STRICT) $(CFLAGS_OPT) -fPIC $(CPPFLAGS_INC) $(HOST_DEFS) $(CFLAGS)
float_DEFS  =
double_DEFS = -DTBM_USE_DOUBLE=1
float_DIR   = $(BUILD)/host
double_DIR  = $(BUILD)/host-double
float_LIB_A  = $(BUILD)/host/libtbm.a
double_LIB_A = $(BUILD)/host-double/libtbm.a

LIB_FLOAT_SO  = $(BUILD)/host/libtbm.so
LIB_FLOAT_A   = $(BUILD)/host/libtbm.a
LIB_DOUBLE_SO = $(BUILD)/host-double/libtbm.so
LIB_DOUBLE_A  = $(BUILD)/host-double/libtbm.a
PORT_LIB      = $(if $(PORT_SRCS),$(BUILD)/host/libtbm_port_linux.a)
APP_BINS      = $(patsubst $(APP_DIR)/%.c,$(BUILD)/host/bin/%,$(APP_SRCS))

.PHONY: all setup venv unity apt-setup check check-callgraph check-symbols check-encapsulation check-schema unit lint \
        pytest hil hil-long hil-setup vm-setup test \
        cross cross-toolchain count count-gate count-baseline bench-tools bench bench-venv pil-setup pil pil-test demo faults degraded clean distclean help FORCE

all: $(LIB_FLOAT_SO) $(LIB_FLOAT_A) $(LIB_DOUBLE_SO) $(LIB_DOUBLE_A) $(APP_BINS)

# A file whose content is the given flags; rewritten (and so newer) only when they
# change, so that changing HOST_DEFS, CC, ... rebuilds what depends on it.
# $(1) file, $(2) content
define flags_rule
$(1): FORCE
	@mkdir -p $$(@D); printf '%s\n' '$(2)' | cmp -s - $$@ || printf '%s\n' '$(2)' >$$@
endef

define no_sources
	@if [ -z "$(strip $(SRCS))" ]; then echo "error: no C sources in $(SRC_DIR)/*.c" >&2; exit 1; fi
endef

# ---------------------------------------------------------------------------
# Host libraries: $(1) = float | double
define host_variant
$(1)_OBJS := $$(patsubst $(SRC_DIR)/%.c,$$($(1)_DIR)/obj/%.o,$$(SRCS))
$$(eval $$(call flags_rule,$$($(1)_DIR)/cflags,$$(CC) $$(HOST_CFLAGS) $$($(1)_DEFS) $$(LDFLAGS)))

$$($(1)_DIR)/obj/%.o: $(SRC_DIR)/%.c $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(HOST_CFLAGS) $$($(1)_DEFS) -MMD -MP -c $$< -o $$@

$$($(1)_DIR)/libtbm.so: $$($(1)_OBJS) $$($(1)_DIR)/cflags tools/check_symbols.sh
	$$(no_sources)
	$$(CC) -shared -Wl,--no-undefined -Wl,-soname,libtbm.so $$(LDFLAGS) -o $$@ $$($(1)_OBJS) -lm
	tools/check_symbols.sh $$@ --nm $$(NM) --dynamic || { rm -f $$@; exit 1; }

$$($(1)_DIR)/libtbm.a: $$($(1)_OBJS)
	$$(no_sources)
	@rm -f $$@
	$$(AR) rcs $$@ $$($(1)_OBJS)

# The node loop and the port-independent port code (firmware/port/common): not libtbm (it calls
# the port), linked before a port (host programs) or a test's fake port (tests/unit/test_node.c).
# A port must therefore not call into it (tbm_port_status_str is for the port's callers).
$(1)_NODE_OBJS := $$(patsubst $(PORT_COMMON_DIR)/%.c,$$($(1)_DIR)/node/%.o,$$(PORT_COMMON_SRCS))
$$($(1)_DIR)/node/%.o: $(PORT_COMMON_DIR)/%.c $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(HOST_CFLAGS) $$($(1)_DEFS) -MMD -MP -c $$< -o $$@
$$($(1)_DIR)/libtbm_node.a: $$($(1)_NODE_OBJS)
	@rm -f $$@
	$$(AR) rcs $$@ $$($(1)_NODE_OBJS)

-include $$($(1)_OBJS:.o=.d) $$($(1)_NODE_OBJS:.o=.d)
endef
$(eval $(call host_variant,float))
$(eval $(call host_variant,double))

# Linux port (CAN, time) for host programs only; never part of libtbm.
PORT_OBJS := $(patsubst $(PORT_LINUX_DIR)/%.c,$(BUILD)/host/port/%.o,$(PORT_SRCS))
$(BUILD)/host/port/%.o: $(PORT_LINUX_DIR)/%.c $(float_DIR)/cflags
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -MMD -MP -c $< -o $@
$(BUILD)/host/libtbm_port_linux.a: $(PORT_OBJS)
	@rm -f $@
	$(AR) rcs $@ $^
-include $(PORT_OBJS:.o=.d)

# Host programs: one per firmware/app/*.c, linked with its own units firmware/app/<program>/*.c
# (e.g. the daemon's configuration, firmware/app/tbm-agent/) and the float library.
APP_UNIT_OBJS := $(patsubst $(APP_DIR)/%.c,$(BUILD)/host/app/%.o,$(APP_UNIT_SRCS))
$(BUILD)/host/app/%.o: $(APP_DIR)/%.c $(float_DIR)/cflags
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -MMD -MP -c $< -o $@
$(foreach b,$(APP_BINS),$(eval $(b): $(filter $(BUILD)/host/app/$(notdir $(b))/%,$(APP_UNIT_OBJS))))
$(APP_BINS): $(BUILD)/host/bin/%: $(APP_DIR)/%.c $(LIB_FLOAT_A) $(BUILD)/host/libtbm_node.a $(PORT_LIB) $(float_DIR)/cflags
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -MMD -MP -MF $@.d $(LDFLAGS) $< $(filter $(BUILD)/host/app/%.o,$^) -o $@ \
	    $(BUILD)/host/libtbm_node.a $(PORT_LIB) $(LIB_FLOAT_A) -lm
-include $(APP_BINS:=.d) $(APP_UNIT_OBJS:.o=.d)

# ---------------------------------------------------------------------------
# Checks: imports of the shared libraries, and the call graph (no recursion,
# no forbidden calls, worst-case stack per public function).
# Two views of the call graph: at -O0 -fno-inline (every call written in the
# source is an edge: recursion and forbidden calls cannot hide behind inlining or
# tail-call elimination) and at the real -O2 (stack sizes of the code that runs).
# $(1) name, $(2) precision (float|double), $(3) extra flags
define callgraph_variant
CG_$(1)_CI := $$(patsubst $(SRC_DIR)/%.c,$(BUILD)/callgraph/$(1)/%.ci,$$(SRCS)) \
              $$(patsubst $(PORT_COMMON_DIR)/%.c,$(BUILD)/callgraph/$(1)/node/%.ci,$$(PORT_COMMON_SRCS))
$(BUILD)/callgraph/$(1)/%.ci: $(SRC_DIR)/%.c $$($(2)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(HOST_CFLAGS) $$($(2)_DEFS) $(3) -fcallgraph-info=su -MMD -MP -MT $$@ -MF $$(@:.ci=.d) -c $$< -o $$(@:.ci=.o)
$(BUILD)/callgraph/$(1)/node/%.ci: $(PORT_COMMON_DIR)/%.c $$($(2)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(HOST_CFLAGS) $$($(2)_DEFS) $(3) -fcallgraph-info=su -MMD -MP -MT $$@ -MF $$(@:.ci=.d) -c $$< -o $$(@:.ci=.o)
-include $$(CG_$(1)_CI:.ci=.d)
endef
$(eval $(call callgraph_variant,float,float,))
$(eval $(call callgraph_variant,double,double,))
$(eval $(call callgraph_variant,src-float,float,-O0 -fno-inline))
$(eval $(call callgraph_variant,src-double,double,-O0 -fno-inline))

check: check-symbols check-callgraph check-encapsulation check-schema check-mutants misra analyzer

# The files generated from the schema (firmware/schema/tbm.toml) and the DBC are up to date
# (tools/gen_schema.py, tools/gen_dbc.py; the codec's staleness needs cantools: make pytest).
check-schema:
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(PYTHON) tools/gen_schema.py --check
	$(PYTHON) tools/gen_dbc.py --check

# The agent's cache and workspace are private to tbm_agent.c (tools/check_encapsulation.py).
check-encapsulation:
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(PYTHON) tools/check_encapsulation.py

check-symbols: $(LIB_FLOAT_SO) $(LIB_DOUBLE_SO) $(LIB_FLOAT_A) $(LIB_DOUBLE_A) \
        $(float_DIR)/libtbm_node.a $(double_DIR)/libtbm_node.a
	tools/check_symbols.sh $(LIB_FLOAT_SO) --nm $(NM) --dynamic
	tools/check_symbols.sh $(LIB_DOUBLE_SO) --nm $(NM) --dynamic
	tools/check_symbols.sh $(LIB_FLOAT_A) --nm $(NM) --static
	tools/check_symbols.sh $(LIB_DOUBLE_A) --nm $(NM) --static
	tools/check_symbols.sh $(float_DIR)/libtbm_node.a --nm $(NM) --static
	tools/check_symbols.sh $(double_DIR)/libtbm_node.a --nm $(NM) --static

check-callgraph: $(CG_float_CI) $(CG_double_CI) $(CG_src-float_CI) $(CG_src-double_CI)
	$(no_sources)
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(PYTHON) tools/check_callgraph.py --no-report --label "source level, float" $(CG_src-float_CI)
	$(PYTHON) tools/check_callgraph.py --no-report --label "source level, double" $(CG_src-double_CI)
	$(PYTHON) tools/check_callgraph.py --label "host float, $(CC) $(CFLAGS_OPT)" $(CG_float_CI)
	$(PYTHON) tools/check_callgraph.py --label "host double, $(CC) $(CFLAGS_OPT)" $(CG_double_CI)

# ---------------------------------------------------------------------------
# Setup: Python env (.venv, hil editable) and Unity. Both scripts are idempotent.
setup: apt-setup venv unity
venv: apt-setup

apt-setup:
	@tools/ensure_apt.sh build-essential xz-utils ca-certificates cmake ninja-build

venv:
	@tools/setup_venv.sh

unity:
	@tools/fetch_unity.sh

$(UNITY_DIR)/VERSION:
	tools/fetch_unity.sh

# ---------------------------------------------------------------------------
# Unity tests: every tests/unit/test_*.c, in float and in double.
UNITY_DEFS    = -DUNITY_INCLUDE_DOUBLE
UNITY_CFLAGS  = -std=c99 -O2 -g -Wall $(UNITY_DEFS) -I$(UNITY_DIR)
UNITY_OBJ     = $(BUILD)/tests/unity/unity.o
TEST_CFLAGS   = $(CFLAGS_STRICT) $(CFLAGS_OPT) $(CPPFLAGS_INC) -isystem $(UNITY_DIR) $(UNITY_DEFS) $(HOST_DEFS) $(CFLAGS)
UNIT_BINS     = $(foreach p,float double,$(addprefix $(BUILD)/tests/$(p)/,$(UNIT_NAMES)))

# Unity itself: its own warnings are not ours (no -Werror, no -Wconversion).
$(UNITY_OBJ): $(UNITY_DIR)/VERSION
	@mkdir -p $(@D)
	$(CC) $(UNITY_CFLAGS) -c $(UNITY_DIR)/unity.c -o $@

define unit_variant
$(BUILD)/tests/$(1)/%.o: $(UNIT_DIR)/%.c $(UNITY_DIR)/VERSION $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(TEST_CFLAGS) $$($(1)_DEFS) -MMD -MP -c $$< -o $$@

$(1)_UNIT_SUPPORT := $$(addprefix $(BUILD)/tests/$(1)/,$$(UNIT_SUPPORT_NAMES:=.o))
$$(addprefix $(BUILD)/tests/$(1)/,$$(UNIT_NAMES)): $(BUILD)/tests/$(1)/%: $(BUILD)/tests/$(1)/%.o $$($(1)_UNIT_SUPPORT) \
        $(UNITY_OBJ) $$($(1)_DIR)/libtbm_node.a $$($(1)_LIB_A)
	$$(CC) $$(LDFLAGS) -o $$@ $$< $$($(1)_UNIT_SUPPORT) $(UNITY_OBJ) $$($(1)_DIR)/libtbm_node.a $$($(1)_LIB_A) -lm

-include $$(addprefix $(BUILD)/tests/$(1)/,$$(UNIT_NAMES:=.d) $$(UNIT_SUPPORT_NAMES:=.d))
endef
$(eval $(call unit_variant,float))
$(eval $(call unit_variant,double))
.SECONDARY: $(foreach p,float double,$(addprefix $(BUILD)/tests/$(p)/,$(UNIT_NAMES:=.o) $(UNIT_SUPPORT_NAMES:=.o)))

# Runs every test binary from the repository root (tests read tests/data/...),
# sums Unity's "N Tests N Failures N Ignored" lines and fails on any failure,
# crash or missing summary.
unit: $(UNIT_BINS)
	@if [ -z "$(strip $(UNIT_SRCS))" ]; then \
	    echo "unit: no Unity tests found ($(UNIT_DIR)/test_*.c); failing so that CI cannot skip them silently" >&2; \
	    exit 1; \
	fi
	@set +e; cd "$(CURDIR)"; tests=0; tfails=0; ignored=0; broken=0; bad=""; \
	for t in $(UNIT_BINS); do \
	    log="$$t.log"; \
	    echo "=== $$t"; \
	    timeout $(UNIT_TIMEOUT) "./$$t" >"$$log" 2>&1; rc=$$?; \
	    cat "$$log"; \
	    sum=$$(sed -n 's/^\([0-9][0-9]*\) Tests \([0-9][0-9]*\) Failures \([0-9][0-9]*\) Ignored.*/\1 \2 \3/p' "$$log" | tail -n1); \
	    if [ -z "$$sum" ]; then \
	        echo "unit: $$t exited with status $$rc without a Unity summary (crash, timeout or no UNITY_END)" >&2; \
	        broken=$$((broken + 1)); bad="$$bad $$t"; continue; \
	    fi; \
	    set -- $$sum; tests=$$((tests + $$1)); tfails=$$((tfails + $$2)); ignored=$$((ignored + $$3)); \
	    if [ "$$2" -ne 0 ]; then bad="$$bad $$t"; \
	    elif [ "$$rc" -ne 0 ]; then \
	        echo "unit: $$t exited with status $$rc although Unity reported no failure" >&2; \
	        broken=$$((broken + 1)); bad="$$bad $$t"; \
	    fi; \
	done; \
	echo "unit: ran $(words $(UNIT_BINS)) test programs ($(words $(UNIT_NAMES)) files x float/double), $$tests tests"; \
	if [ -n "$$bad" ]; then echo "unit: FAILED:$$bad" >&2; fi; \
	echo "unit: $$((tests - tfails - ignored)) passed, $$((tfails + broken)) failed, $$ignored skipped"; \
	[ -z "$$bad" ]

# ---------------------------------------------------------------------------
# ruff and mypy (configured in hil/pyproject.toml): the package strictly, the tests without requiring
# annotations.
MYPY_TESTS_FLAGS = --allow-untyped-defs --allow-incomplete-defs --allow-untyped-calls --allow-any-generics \
                   --no-warn-return-any
lint: setup
	$(VENV)/bin/ruff check --config hil/pyproject.toml hil/src tests
	$(VENV)/bin/mypy --config-file hil/pyproject.toml
	$(VENV)/bin/mypy --config-file hil/pyproject.toml $(MYPY_TESTS_FLAGS) tests

# ---------------------------------------------------------------------------
# pytest against the built libraries (pytest exit 5 = nothing collected = failure).
TBM_LIB_ENV = TBM_LIB="$(abspath $(LIB_FLOAT_SO))" TBM_LIB_DOUBLE="$(abspath $(LIB_DOUBLE_SO))"

pytest: all setup hil-setup vm-setup pil-setup
	@set +e; cd "$(CURDIR)"; \
	echo "$(TBM_LIB_ENV) $(VENV)/bin/python -m pytest -q -m 'not hil and not pil' $(PYTEST_ARGS) $(PYTEST_DIR)"; \
	$(TBM_LIB_ENV) $(VENV)/bin/python -m pytest -q -m 'not hil and not pil' $(PYTEST_ARGS) $(PYTEST_DIR); rc=$$?; \
	if [ "$$rc" -eq 5 ]; then \
	    echo "pytest: no tests were collected in $(PYTEST_DIR)/; failing so that CI cannot pass silently" >&2; exit 1; \
	fi; \
	exit $$rc

# Debian packages of the HIL rig and its tests, natively: ip (iproute2) and modprobe (kmod) for
# tools/vcan_up.sh, candump (can-utils) for tests/test_vm.py.
hil-setup:
	@tools/ensure_apt.sh iproute2 kmod can-utils

# The VM fallback for kernels without SocketCAN (hil/src/tbmhil/bus/vm.py): QEMU, Debian's kernel, busybox,
# and what virtme-ng runs on the host (modprobe/depmod: kmod; file, on busybox) and the guest's
# tools/vcan_up.sh (ip, modprobe). The guest sees the host's files, so it has what hil-setup installs.
# The same list as APT_PACKAGES in hil/src/tbmhil/bus/vm.py (tests/test_setup_lists.py checks it).
vm-setup:
	@tools/ensure_apt.sh qemu-system-x86 linux-image-amd64 busybox-static kmod file iproute2

# HIL tests over vcan0 (pytest -m hil): natively where the kernel has SocketCAN, else all of them
# in ONE virtme-ng VM boot (python -m tbmhil.bus.vm). Says which; fails if none ran.
# HIL_MARK: which HIL tests; `make hil-long` runs the long ones (marker long, more than 30 min in the VM).
HIL_MARK ?= hil and not long
HIL_PYTEST = $(VENV)/bin/python -m pytest -q -m '$(HIL_MARK)' -p no:cacheprovider $(PYTEST_ARGS) $(PYTEST_DIR)
hil: all setup hil-setup vm-setup pil-setup
	@set +e; cd "$(CURDIR)"; \
	if $(VENV)/bin/python -c "import sys; from tbmhil.bus import vm; ok, why = vm.can_support('vcan0'); print('hil: ' + why); sys.exit(0 if ok else 1)"; then \
	    echo "hil: running the HIL tests natively on vcan0"; \
	    $(TBM_LIB_ENV) $(HIL_PYTEST); rc=$$?; \
	else \
	    echo "hil: running the HIL tests in one virtme-ng VM (software emulation)"; \
	    mkdir -p $(BUILD)/hil; \
	    $(VENV)/bin/python -m tbmhil.bus.vm --rwdir $(CURDIR)/$(BUILD)/hil --env TBM_LIB=$(CURDIR)/$(LIB_FLOAT_SO) \
	        --env TBM_LIB_DOUBLE=$(CURDIR)/$(LIB_DOUBLE_SO) --env TBM_HIL_OUT=$(CURDIR)/$(BUILD)/hil \
	        --timeout 3000 -- $(HIL_PYTEST); rc=$$?; \
	fi; \
	if [ "$$rc" -eq 5 ]; then echo "hil: no HIL tests were collected; failing" >&2; exit 1; fi; \
	exit $$rc

# The long HIL tests (n = 32 over 16 agent processes on vcan0, docs/hil.md): not part of `make test`.
hil-long:
	$(MAKE) hil HIL_MARK='hil and long'

# sanitize, fuzz-short and mutants: quality.mk (docs/quality.md)
test: check unit lint sanitize fuzz-short mutants count-gate pytest pil-test hil

demo: all setup hil-setup vm-setup pil-setup
	$(TBM_LIB_ENV) $(VENV)/bin/tbm-hil demo $(DEMO_ARGS)

# Every fault kind of --fault once (plant faults in sim, bus faults on the loopback bus: no SocketCAN, no VM)
# and the table of docs/faults.md from those runs; the summaries in build/faults/.
FAULTS_ARGS ?=
faults: all setup
	$(TBM_LIB_ENV) $(VENV)/bin/python tools/faults_table.py --out $(BUILD)/faults --doc docs/faults.md $(FAULTS_ARGS)

# The speed band the machine still holds in degraded operation (an agent dies, a drive fails: torque
# lost or stuck) at the step scenario's load, nonlinear plant (tools/degraded_band.py): the table of
# docs/safety.md; every run's figures in build/degraded/band.json. About half an hour.
degraded: all setup
	$(TBM_LIB_ENV) $(VENV)/bin/python tools/degraded_band.py --doc docs/safety.md --json $(BUILD)/degraded/band.json $(DEGRADED_ARGS)

# ---------------------------------------------------------------------------
# Bare-metal cross images (newlib-nano, no syscalls, no heap): $(1) = target
cross-toolchain:
	@tools/ensure_apt.sh gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi

# The image: firmware/cross/*.c (startup.c, main.c, ...), the bare-metal port
# firmware/port/baremetal/*.c and the node loop firmware/port/common/*.c, linked with the
# target's libtbm.a.
CROSS_IMG_SRCS := $(sort $(wildcard $(CROSS_DIR)/*.c))
# The machine the images are generated for (its agents' caches become const data, tools/gen_cache.py).
CROSS_MACHINE ?= firmware/machines/n4_m2.toml
CROSS_PORT_SRCS := $(sort $(wildcard $(PORT_BAREMETAL_DIR)/*.c))
# The processor-in-the-loop images (build/cross/<target>/pil.elf, docs/hil.md): the same image with
# the port of QEMU's MPS2 boards (SLCAN over the UART) instead of the stub; board per target.
PORT_MPS2_DIR ?= firmware/port/mps2
PIL_PORT_SRCS := $(sort $(wildcard $(PORT_MPS2_DIR)/*.c))
cortex-m4f_BOARD = mps2-an386
cortex-m7_BOARD  = mps2-an500

define cross_target
$(1)_DIR   := $(BUILD)/cross/$(1)
$(1)_OBJS  := $$(patsubst $(SRC_DIR)/%.c,$$($(1)_DIR)/obj/%.o,$$(SRCS))
$(1)_IMG   := $$($(1)_DIR)/gen/machine.o \
              $$(patsubst $(CROSS_DIR)/%.c,$$($(1)_DIR)/image/%.o,$$(CROSS_IMG_SRCS)) \
              $$(patsubst $(PORT_BAREMETAL_DIR)/%.c,$$($(1)_DIR)/port/%.o,$$(CROSS_PORT_SRCS)) \
              $$(patsubst $(PORT_COMMON_DIR)/%.c,$$($(1)_DIR)/node/%.o,$$(PORT_COMMON_SRCS))
$$(eval $$(call flags_rule,$$($(1)_DIR)/cflags,$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) $$(CROSS_LDFLAGS)))

$$($(1)_DIR)/obj/%.o: $(SRC_DIR)/%.c $$($(1)_DIR)/cflags | cross-toolchain
	@mkdir -p $$(@D)
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

# The cache generator's library: the host compiler with the target's layout (TBM_MAX_*, precision),
# so that the host builds each agent exactly as the target would store it.
$(BUILD)/gen/$(1)/libtbm.so: $$(SRCS) $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(CC) $$(CFLAGS_STRICT) -O2 -fPIC $$(CPPFLAGS_INC) $$(CROSS_DEFS) $$($(1)_DEFS) -shared -Wl,--no-undefined \
	    -o $$@ $$(SRCS) -lm

$$($(1)_DIR)/gen/machine.c: $$(CROSS_MACHINE) tools/gen_cache.py $(BUILD)/gen/$(1)/libtbm.so | venv
	$$(VENV)/bin/python tools/gen_cache.py --machine $$(CROSS_MACHINE) --lib $(BUILD)/gen/$(1)/libtbm.so --out $$@

$$($(1)_DIR)/gen/machine.o: $$($(1)_DIR)/gen/machine.c $$($(1)_DIR)/cflags | cross-toolchain
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

$$($(1)_DIR)/image/%.o: $(CROSS_DIR)/%.c $$($(1)_DIR)/cflags | cross-toolchain
	@mkdir -p $$(@D)
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -DTBM_CROSS_NUM_IRQ=$$($(1)_NUM_IRQ) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

$$($(1)_DIR)/port/%.o: $(PORT_BAREMETAL_DIR)/%.c $$($(1)_DIR)/cflags | cross-toolchain
	@mkdir -p $$(@D)
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

$$($(1)_DIR)/node/%.o: $(PORT_COMMON_DIR)/%.c $$($(1)_DIR)/cflags | cross-toolchain
	@mkdir -p $$(@D)
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

$$($(1)_DIR)/pil/%.o: $(PORT_MPS2_DIR)/%.c $$($(1)_DIR)/cflags | cross-toolchain
	@mkdir -p $$(@D)
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_CFLAGS) $$($(1)_DEFS) -fcallgraph-info=su -MMD -MP -c $$< -o $$@

$(1)_PIL_IMG := $$(filter-out $$($(1)_DIR)/port/%,$$($(1)_IMG)) \
                $$(patsubst $(PORT_MPS2_DIR)/%.c,$$($(1)_DIR)/pil/%.o,$$(PIL_PORT_SRCS))
$$($(1)_DIR)/pil.elf: $$($(1)_PIL_IMG) $$($(1)_DIR)/libtbm.a $(PORT_MPS2_DIR)/mps2.ld $(CROSS_DIR)/sections.ld \
        $$($(1)_DIR)/cflags tools/check_symbols.sh
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_LDFLAGS) -L$(PORT_MPS2_DIR) -T $(PORT_MPS2_DIR)/mps2.ld \
	    -Wl,-Map=$$($(1)_DIR)/pil.map -o $$@ $$($(1)_PIL_IMG) $$($(1)_DIR)/libtbm.a -lm
	tools/check_symbols.sh $$@ --nm $$(CROSS_NM) --static || { rm -f $$@; exit 1; }

$$($(1)_DIR)/libtbm.a: $$($(1)_OBJS)
	$$(no_sources)
	@rm -f $$@
	$$(CROSS_AR) rcs $$@ $$($(1)_OBJS)

$$($(1)_DIR)/tbm.elf: $$($(1)_IMG) $$($(1)_DIR)/libtbm.a $(CROSS_DIR)/$(1).ld $(CROSS_DIR)/sections.ld \
        $$($(1)_DIR)/cflags tools/check_symbols.sh
	$$(CROSS_CC) $$($(1)_ARCH) $$(CROSS_LDFLAGS) -T $(CROSS_DIR)/$(1).ld -Wl,-Map=$$($(1)_DIR)/tbm.map \
	    -o $$@ $$($(1)_IMG) $$($(1)_DIR)/libtbm.a -lm
	tools/check_symbols.sh $$($(1)_DIR)/libtbm.a --nm $$(CROSS_NM) --static || { rm -f $$@; exit 1; }
	tools/check_symbols.sh $$@ --nm $$(CROSS_NM) --static || { rm -f $$@; exit 1; }
	@if [ -n "$$($(1)_NO_DOUBLE)" ] && $$(CROSS_NM) $$@ | grep -E ' (__aeabi_d[a-z0-9]*|__aeabi_[fil]2d|__[a-z]*df[23])$$$$'; then \
	    echo "$$@: double-precision arithmetic linked into a single-precision image (above)" >&2; rm -f $$@; exit 1; \
	fi

-include $$($(1)_OBJS:.o=.d) $$($(1)_IMG:.o=.d) $$($(1)_PIL_IMG:.o=.d)
endef
$(foreach t,$(CROSS_TARGETS),$(eval $(call cross_target,$(t))))

# nm value of an absolute linker-script symbol, in decimal: $(1) elf, $(2) symbol
cross_sym = $$(( 0x$$($(CROSS_NM) $(1) | awk '$$3 == "$(2)" { print $$1 }') ))

cross: $(foreach t,$(CROSS_TARGETS),$(BUILD)/cross/$(t)/tbm.elf $(BUILD)/cross/$(t)/pil.elf)
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	@$(foreach t,$(CROSS_TARGETS),\
	    $(PYTHON) tools/check_callgraph.py --label "$(t), $(CROSS_CC) -Os" --root Reset_Handler \
	        --stack-limit $(call cross_sym,$(BUILD)/cross/$(t)/tbm.elf,__stack_size) \
	        $($(t)_OBJS:.o=.ci) $($(t)_IMG:.o=.ci) && ) true
	@echo
	@printf '%-11s  %-30s  %-30s  %s\n' target "flash = text+data" "RAM = data+bss" "stack (reserved)"
	@for t in $(CROSS_TARGETS); do \
	    elf=$(BUILD)/cross/$$t/tbm.elf; \
	    read -r text data bss _ < <($(CROSS_SIZE) -B "$$elf" | tail -n1); \
	    flash_cap=$(call cross_sym,$$elf,__flash_size); ram_cap=$(call cross_sym,$$elf,__ram_size); \
	    stack=$(call cross_sym,$$elf,__stack_size); \
	    awk -v t="$$t" -v f=$$((text + data)) -v fc="$$flash_cap" -v r=$$((data + bss)) -v rc="$$ram_cap" -v s="$$stack" \
	        'BEGIN { printf "%-11s  %8d B %5.1f%% of %5d KiB  %8d B %5.1f%% of %5d KiB  %8d B\n", \
	                 t, f, 100 * f / fc, fc / 1024, r, 100 * r / rc, rc / 1024, s }'; \
	done
	@echo "(stack: reserved at the top of RAM, not included in RAM; heap: none)"

# ---------------------------------------------------------------------------
# Sanitizers, fuzzing, static analysis, mutants (docs/quality.md).
include quality.mk

# Instruction counts on an emulated Cortex-M4F (firmware/bench/bench.c; docs/controller.md): the
# bench program, compiled with the cortex-m4f flags of `make cross` and linked with its libtbm.a,
# runs in QEMU's mps2-an386 under -icount shift=0 (one instruction = 1 ns of virtual time) and
# prints the counts over semihosting.
BENCH_DIR   ?= firmware/bench
BENCH_BUILD  = $(BUILD)/bench/cortex-m4f
BENCH_OBJS  := $(patsubst $(BENCH_DIR)/%.c,$(BENCH_BUILD)/%.o,$(sort $(wildcard $(BENCH_DIR)/*.c))) \
               $(BENCH_BUILD)/startup.o
QEMU_COUNT   = qemu-system-arm -M mps2-an386 -icount shift=0 -nographic -monitor none -serial none \
               -semihosting-config enable=on,target=native

bench-tools: cross-toolchain pil-setup

# QEMU for the emulated Cortex-M boards: make count, and the PIL runs of the tbmhil package (tbm-hil run --pil;
# the targets that run the package install it). The list is tbmhil.bus.pil.APT_PACKAGES (tests/test_setup_lists.py).
pil-setup:
	@tools/ensure_apt.sh qemu-system-arm

# BENCH_DEFS: what-if settings of the bench (firmware/bench/bench.c), e.g. -DBENCH_QP_ACCURACY=1e-6.
BENCH_DEFS ?=
$(eval $(call flags_rule,$(BENCH_BUILD)/defs,$(BENCH_DEFS)))
$(BENCH_BUILD)/%.o: $(BENCH_DIR)/%.c $(cortex-m4f_DIR)/cflags $(BENCH_BUILD)/defs | cross-toolchain
	@mkdir -p $(@D)
	$(CROSS_CC) $(cortex-m4f_ARCH) $(CROSS_CFLAGS) $(cortex-m4f_DEFS) $(BENCH_DEFS) -MMD -MP -c $< -o $@

$(BENCH_BUILD)/startup.o: $(CROSS_DIR)/startup.c $(cortex-m4f_DIR)/cflags | cross-toolchain
	@mkdir -p $(@D)
	$(CROSS_CC) $(cortex-m4f_ARCH) $(CROSS_CFLAGS) $(cortex-m4f_DEFS) -MMD -MP -c $< -o $@

$(BENCH_BUILD)/bench.elf: $(BENCH_OBJS) $(cortex-m4f_DIR)/libtbm.a $(BENCH_DIR)/mps2-an386.ld $(CROSS_DIR)/sections.ld
	$(CROSS_CC) $(cortex-m4f_ARCH) $(CROSS_LDFLAGS) -T $(BENCH_DIR)/mps2-an386.ld -Wl,-Map=$(BENCH_BUILD)/bench.map \
	    -o $@ $(BENCH_OBJS) $(cortex-m4f_DIR)/libtbm.a -lm
-include $(BENCH_OBJS:.o=.d)

count: $(BENCH_BUILD)/bench.elf | bench-tools
	$(QEMU_COUNT) -kernel $<

# Processor in the loop (docs/hil.md): every agent is build/cross/<target>/pil.elf in its own QEMU, over
# SLCAN on the serial socket, lockstep against the plant (tbmhil.bus.pil). pil-test: the PIL tests of
# tests/test_pil.py (a 1-s set2 run on the M4F against sim); pil: a 10-s set2 run on the M4F (PIL_ARGS to
# change it, e.g. PIL_ARGS='--pil cortex-m7'), out/pil.json and out/pil.rrd. The package list of
# bench-tools is tbmhil.bus.pil.APT_PACKAGES (tests/test_setup_lists.py).
PIL_ARGS ?= --pil cortex-m4f
PIL_IMAGES = $(foreach t,$(CROSS_TARGETS),$(BUILD)/cross/$(t)/pil.elf)
pil-test: all setup bench-tools $(PIL_IMAGES)
	@cd "$(CURDIR)"; set +e; \
	$(TBM_LIB_ENV) $(VENV)/bin/python -m pytest -q -m pil $(PYTEST_ARGS) $(PYTEST_DIR)/test_pil.py; rc=$$?; \
	if [ "$$rc" -eq 5 ]; then echo "pil-test: no PIL tests were collected; failing" >&2; exit 1; fi; \
	exit $$rc

pil: all setup bench-tools $(PIL_IMAGES)
	@mkdir -p out
	$(TBM_LIB_ENV) $(VENV)/bin/tbm-hil run $(PIL_ARGS) --scenario set2 --duration 10 --quiet \
	    --summary out/pil.json --rrd out/pil.rrd
	@$(PYTHON) -c "import json; p = json.load(open('out/pil.json'))['pil']; print(json.dumps({k: p[k] for k in ('target', 'samples', 'instructions_per_sample', 'critical_path_instructions', 'cycles_estimate', 'cpi_assumed')}, indent=1))"

# The regression gate (tools/count_gate.py): the counts of a fresh run against the baseline checked in
# at COUNT_BASELINE; a count more than 2 % (or one tick) above it fails. Deterministic, so it gates
# make test. To accept a change of the counts, rewrite the baseline (make count-baseline) and commit
# it with the change. QEMU writes the semihosting console to stderr. A bench with BENCH_DEFS writes
# its own file: agents of 4 motors (the busload critical path, --per-agent 4) by
#   make BUILD=build-b8 count-baseline BENCH_DEFS=-DBENCH_MOTORS=8 COUNT_BASELINE=firmware/bench/baseline/cortex-m4f-4-per-agent.json
COUNT_BASELINE ?= $(BENCH_DIR)/baseline/cortex-m4f.json
COUNT_OUT       = $(BENCH_BUILD)/count.txt
COUNT_VERSIONS  = --toolchain "$$($(CROSS_CC) --version | head -n1)" --qemu "$$(qemu-system-arm --version | head -n1)"
COUNT_BASELINE_DEFAULT = $(BENCH_DIR)/baseline/cortex-m4f.json
count_gate_default = @if [ -n "$(strip $(BENCH_DEFS)$(CROSS_EXTRA_CFLAGS))" ] && [ "$(COUNT_BASELINE)" = "$(COUNT_BASELINE_DEFAULT)" ]; then \
	    echo "$@: $(COUNT_BASELINE_DEFAULT) is of the default bench and build; unset BENCH_DEFS and CROSS_EXTRA_CFLAGS, or give another COUNT_BASELINE" >&2; exit 2; fi
count-gate: $(BENCH_BUILD)/bench.elf | bench-tools
	$(count_gate_default)
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(QEMU_COUNT) -kernel $< 2>&1 | tee $(COUNT_OUT).tmp
	@mv $(COUNT_OUT).tmp $(COUNT_OUT)
	$(PYTHON) tools/count_gate.py --baseline $(COUNT_BASELINE) $(COUNT_VERSIONS) $(COUNT_OUT)

count-baseline: $(BENCH_BUILD)/bench.elf | bench-tools
	$(count_gate_default)
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(QEMU_COUNT) -kernel $< 2>&1 | tee $(COUNT_OUT).tmp
	@mv $(COUNT_OUT).tmp $(COUNT_OUT)
	$(PYTHON) tools/count_gate.py --baseline $(COUNT_BASELINE) $(COUNT_VERSIONS) --write $(COUNT_OUT)

# The QP solver against its peers (tools/bench_qp.py; README: the table). Not in make test: the
# times depend on the machine and its load. The agents' QPs are recorded from closed loops through
# the binding (.venv), the project's solver is timed in C (firmware/bench/host/qp_time.c, the float
# library), the peers (tools/bench_requirements.txt) run in their own venv, BENCH_VENV.
BENCH_VENV  ?= $(BUILD)/bench/venv
BENCH_OUT    = $(BUILD)/bench
BENCH_ARGS  ?=
$(BENCH_OUT)/host/qp_time: $(BENCH_DIR)/host/qp_time.c $(LIB_FLOAT_A) $(float_DIR)/cflags
	@mkdir -p $(@D)
	$(CC) $(HOST_CFLAGS) -MMD -MP $(LDFLAGS) $< -o $@ $(LIB_FLOAT_A) -lm
-include $(BENCH_OUT)/host/qp_time.d

bench-venv:
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	@[ -x $(BENCH_VENV)/bin/python ] || $(PYTHON) -m venv $(BENCH_VENV) || { tools/ensure_apt.sh python3-venv && $(PYTHON) -m venv $(BENCH_VENV); }
	$(BENCH_VENV)/bin/python -m pip install -q -r tools/bench_requirements.txt

bench: all setup bench-venv $(BENCH_OUT)/host/qp_time
	$(TBM_LIB_ENV) $(VENV)/bin/python tools/bench_qp.py record --out $(BENCH_OUT)/qps.bin $(BENCH_ARGS)
	$(BENCH_OUT)/host/qp_time $(BENCH_OUT)/qps.bin $(BENCH_OUT)/tbm.bin
	$(BENCH_VENV)/bin/python tools/bench_qp.py solve --qps $(BENCH_OUT)/qps.bin --tbm $(BENCH_OUT)/tbm.bin \
	    --out $(BENCH_OUT)/qp.json | tee $(BENCH_OUT)/qp.txt

# ---------------------------------------------------------------------------
clean:
	rm -rf $(BUILD)/host $(BUILD)/host-double $(BUILD)/callgraph $(BUILD)/tests $(BUILD)/cross
	rm -rf $(BUILD)/asan $(BUILD)/asan-clang $(BUILD)/fuzz $(BUILD)/misra $(BUILD)/analyzer $(BUILD)/mutants

# also removes the fetched third-party code, the stamps and the Python env
distclean: clean
	rm -rf $(BUILD) $(VENV)

# One line per target (tests/test_make_help.py checks that every .PHONY target has one, and that
# it names the target's phony prerequisites).
help:
	@echo "make [all]             host libraries build/host{,-double}/libtbm.{so,a} (float/double; the .so symbol-checked) and the firmware/app programs in build/host/bin/"
	@echo "make setup             = apt-setup + venv + unity"
	@echo "make apt-setup         Debian packages for building: build-essential xz-utils ca-certificates cmake ninja-build (the wheel's C build) (tools/ensure_apt.sh: installs them as root, else prints the command)"
	@echo "make venv              first apt-setup; .venv: hil[test,dev,vm] editable (tbmhil, tbm-hil, the C library built by scikit-build-core) at the versions of hil/constraints.txt (tools/setup_venv.sh)"
	@echo "make unity             Unity into build/third_party/unity (tools/fetch_unity.sh: upstream git, else Debian's ntpsec source)"
	@echo "make hil-setup         Debian packages of the HIL rig and its tests: iproute2 kmod (tools/vcan_up.sh) can-utils (candump)"
	@echo "make vm-setup          Debian packages of the virtme-ng VM fallback: qemu-system-x86 linux-image-amd64 busybox-static kmod file iproute2"
	@echo "make check             = check-symbols + check-callgraph + check-encapsulation + check-schema + check-mutants + misra + analyzer"
	@echo "make check-symbols     no heap, stdio, exit/abort or OS calls in the host libraries and libtbm_node.a (tools/check_symbols.sh)"
	@echo "make check-callgraph   host call graphs at -O0 -fno-inline and -O2: no recursion, no forbidden calls, worst-case stack (tools/check_callgraph.py)"
	@echo "make check-encapsulation  the agent's cache and workspace private to tbm_agent.c (tools/check_encapsulation.py)"
	@echo "make check-schema      the files generated from firmware/schema/tbm.toml up to date (tools/gen_schema.py --check, gen_dbc.py --check)"
	@echo "make unit              Unity tests tests/unit/test_*.c, each against the float and the double library; fails on a failure, crash or missing summary"
	@echo "make lint              first setup; ruff and mypy on hil/src (strict) and tests/"
	@echo "make pytest            pytest tests/ without the HIL and PIL tests (-m 'not hil and not pil'; the vm tests boot virtme-ng VMs; the wheel is built and installed into a fresh venv); first all, setup, hil-setup, vm-setup, pil-setup"
	@echo "make hil               HIL tests (pytest -m 'hil and not long') over vcan0, natively or all in one virtme-ng VM where the kernel has no SocketCAN; first all, setup, hil-setup, vm-setup, pil-setup"
	@echo "make hil-long          the long HIL tests (marker long: n = 32 over 16 agents, more than 30 min in the VM), as make hil; not part of make test"
	@echo "make test              = check + unit + lint + sanitize + fuzz-short + mutants + count-gate + pytest + pil-test + hil (CI: .ci/run runs make test and make cross)"
	@echo "make unit-asan         first unity; the Unity tests under ASan+UBSan with gcc (quality.mk)"
	@echo "make unit-asan-clang   first unity, clang-deps; the Unity tests under ASan+UBSan with clang"
	@echo "make unit-valgrind     valgrind memcheck on three unit programs (test_proto test_bus test_qp; installs valgrind)"
	@echo "make sanitize          = unit-asan + unit-asan-clang + unit-valgrind"
	@echo "make clang-deps        Debian packages clang libclang-rt-14-dev (the sanitizer and libFuzzer builds)"
	@echo "make fuzz-build        the fuzz harnesses of the bus node (tests/fuzz): libFuzzer (clang) and random driver (gcc), float and double, ASan+UBSan"
	@echo "make fuzz              the bus node's receive path fuzzed: FUZZ_S=600 s of libFuzzer in total, FUZZ_N=5000 random inputs per precision; keeps build/fuzz/corpus-*"
	@echo "make fuzz-short        the fuzz run of make test: about 30 s of libFuzzer from the seeds, 300 random inputs per precision"
	@echo "make misra             cppcheck's MISRA C:2012 addon against tools/misra_deviations.txt, 0 unexplained (installs cppcheck python3)"
	@echo "make analyzer          gcc -fanalyzer over the library and the node loop, float and double: no diagnostics"
	@echo "make mutants           every mutant of tools/mutants.toml must be killed by the float unit tests (tools/mutants.py; first unity)"
	@echo "make check-mutants     every mutant's snippet of tools/mutants.toml still occurs exactly once"
	@echo "make cross-toolchain   Debian packages gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi"
	@echo "make cross             Cortex-M4F (float) and Cortex-M7 (double) images build/cross/*/tbm.elf and the PIL images build/cross/*/pil.elf (installs cross-toolchain); call graph and stack from Reset_Handler; flash/RAM/stack table"
	@echo "make bench-tools       = cross-toolchain + pil-setup"
	@echo "make pil-setup         Debian package qemu-system-arm (the emulated Cortex-M boards of make count and tbm-hil run --pil)"
	@echo "make pil-test          the PIL tests (tests/test_pil.py -m pil): the cross image in QEMU per agent, lockstep against sim; first all, setup, bench-tools"
	@echo "make pil               a 10-s set2 PIL run on the Cortex-M4F (tbm-hil run --pil, PIL_ARGS), out/pil.json and out/pil.rrd; first all, setup, bench-tools"
	@echo "make count             instruction counts of the controller on an emulated Cortex-M4F (QEMU mps2-an386, -icount shift=0, SysTick calibrated; firmware/bench); first bench-tools"
	@echo "make count-gate        the regression gate: make count's instruction counts against firmware/bench/baseline/cortex-m4f.json, fails on a count more than 2 % (or one tick) above it (tools/count_gate.py); first bench-tools"
	@echo "make count-baseline    rewrite firmware/bench/baseline/cortex-m4f.json from a fresh make count (commit it with the change that moved the counts); first bench-tools"
	@echo "make bench-venv        first python3 (python3-venv); build/bench/venv with the QP peers of tools/bench_requirements.txt (DAQP, OSQP, proxsuite, quadprog)"
	@echo "make bench             first all, setup, bench-venv; >= 1000 agent QPs from closed loops, the project's solver (timed in C) against DAQP, OSQP, quadprog, proxsuite: build/bench/qp.json and the table in build/bench/qp.txt (tools/bench_qp.py)"
	@echo "make demo              tbm-hil demo: set3 over vcan0 with two tbm-agent processes, outputs in out/ (in a VM without SocketCAN: 10 s there; DEMO_ARGS=--duration 60 for the full run); first all, setup, hil-setup, vm-setup, pil-setup"
	@echo "make faults            every --fault kind once (sim: plant faults; run --loopback: bus faults, no VM), the table of docs/faults.md; first all, setup"
	@echo "make degraded          the speed band held when an agent dies or a drive fails (tools/degraded_band.py, nonlinear plant), the table of docs/safety.md; first all, setup"
	@echo "make clean             remove the build products (keeps build/third_party and .venv)"
	@echo "make distclean         clean, then remove build/ (third-party code, stamps) and .venv"
	@echo "make help              this list"

FORCE:
