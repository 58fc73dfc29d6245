# SPDX-License-Identifier: Apache-2.0
# quality.mk -- included by the Makefile: the Unity tests under sanitizers, the fuzz harness of
# the bus node, static analysis (cppcheck's MISRA C:2012 addon, gcc -fanalyzer) and the mutation
# check of the safety-relevant code. docs/quality.md says what each finds and what it measured.
# Uses the Makefile's variables (SRCS, CFLAGS_STRICT, CPPFLAGS_INC, BUILD, ...).

.PHONY: unit-asan unit-asan-clang unit-valgrind sanitize fuzz fuzz-short fuzz-build clang-deps misra \
        analyzer mutants check-mutants

# ---------------------------------------------------------------------------
# Sanitizers. float-cast-overflow is not part of gcc's -fsanitize=undefined, and a float-to-integer
# conversion out of range (the codec's quantisation) is undefined behaviour: it is added. Float
# division by zero is not: C99 Annex F defines it, and the library relies on isfinite() after it.
SAN_FLAGS = -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all -fno-omit-frame-pointer
SAN_ENV   = ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1 \
            UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1

clang-deps:
	@tools/ensure_apt.sh clang clang-14 libclang-rt-14-dev

# The plain unit rules, built into another BUILD directory with the sanitizers in CFLAGS/LDFLAGS:
# every test and the library under test are instrumented (Unity itself is not: not our code).
unit-asan: unity
	@echo "unit-asan: the Unity tests with $(CC) $(SAN_FLAGS)"
	+@$(SAN_ENV) $(MAKE) --no-print-directory unit BUILD=$(BUILD)/asan CFLAGS="$(SAN_FLAGS)" LDFLAGS="$(SAN_FLAGS)"

unit-asan-clang: unity clang-deps
	@echo "unit-asan-clang: the Unity tests with clang $(SAN_FLAGS)"
	+@$(SAN_ENV) $(MAKE) --no-print-directory unit CC=clang BUILD=$(BUILD)/asan-clang CFLAGS="$(SAN_FLAGS)" \
	    LDFLAGS="$(SAN_FLAGS)"

# valgrind (memcheck) on the plain build of the unit programs of the receive path and the solver.
VALGRIND_UNITS ?= test_proto test_bus test_qp
unit-valgrind: $(addprefix $(BUILD)/tests/float/,$(VALGRIND_UNITS))
	@tools/ensure_apt.sh valgrind
	@set -e; cd "$(CURDIR)"; for t in $(VALGRIND_UNITS); do \
	    echo "=== valgrind $(BUILD)/tests/float/$$t"; \
	    valgrind -q --error-exitcode=99 --leak-check=full --errors-for-leak-kinds=all \
	        "./$(BUILD)/tests/float/$$t" >"$(BUILD)/tests/float/$$t.valgrind.log" 2>&1 \
	        || { cat "$(BUILD)/tests/float/$$t.valgrind.log"; echo "unit-valgrind: $$t FAILED" >&2; exit 1; }; \
	    tail -n 2 "$(BUILD)/tests/float/$$t.valgrind.log"; \
	done; echo "unit-valgrind: $(words $(VALGRIND_UNITS)) programs, no memcheck errors, no leaks"

sanitize: unit-asan unit-asan-clang unit-valgrind

# ---------------------------------------------------------------------------
# Fuzzing (tests/fuzz/): the harness fuzz_bus.c with two front ends, libFuzzer (clang) and the
# random driver driver.c (gcc), each in float and double, all with ASan and UBSan. The library is
# built with the bare-metal image's sizes (CROSS_DEFS): what is fuzzed is what is deployed.
FUZZ_DIR    = $(BUILD)/fuzz
FUZZ_DEFS  ?= $(CROSS_DEFS)
# make fuzz: seconds of libFuzzer in total (half float, half double) and random inputs per precision
FUZZ_S     ?= 600
FUZZ_N     ?= 5000
FUZZ_SEED  ?= 1
# make test (fuzz-short): about 30 s of libFuzzer
FUZZ_TEST_S ?= 30
FUZZ_TEST_N ?= 300
FUZZ_CFLAGS = $(CFLAGS_STRICT) -O2 -g $(CPPFLAGS_INC) $(FUZZ_DEFS) $(SAN_FLAGS)
FUZZ_HARNESS = tests/fuzz/fuzz_bus.c

# libFuzzer's coverage feedback (and comparison tracing) only in the receive path and the harness:
# in the QP's and the model's loops it costs most of the time and guides nothing (their branches
# depend on the numbers, not on the frames' structure). Every file has ASan and UBSan.
FUZZ_COVERAGE ?= tbm_bus.c tbm_proto.c tbm_codec.c
FZ_LF_CFLAGS  = -fsanitize=fuzzer-no-link
FZ_LF_LDFLAGS = $(SAN_FLAGS) -fsanitize=fuzzer
FZ_DRV_CFLAGS =
FZ_DRV_LDFLAGS = $(SAN_FLAGS)

# $(1) float|double, $(2) lf (libFuzzer, clang) | drv (random driver, gcc), $(3) compiler,
# $(4) / $(5) the NAMES of the variables with the extra compile / the link flags (the flags hold
# commas, which $(call) would split), $(6) front-end sources, $(7) output name
define fuzz_variant
FZ_$(1)_$(2) := $(FUZZ_DIR)/$(1)-$(2)
FZ_$(1)_$(2)_OBJS := $$(patsubst $(SRC_DIR)/%.c,$$(FZ_$(1)_$(2))/lib/%.o,$$(SRCS)) \
                     $$(patsubst tests/fuzz/%.c,$$(FZ_$(1)_$(2))/fz/%.o,$(FUZZ_HARNESS) $(6))
$$(eval $$(call flags_rule,$$(FZ_$(1)_$(2))/cflags,$(3) $$(FUZZ_CFLAGS) $$($(1)_DEFS) $$($(4)) $$($(5))))
$$(FZ_$(1)_$(2))/lib/%.o: $(SRC_DIR)/%.c $$(FZ_$(1)_$(2))/cflags | $(if $(filter lf,$(2)),clang-deps)
	@mkdir -p $$(@D)
	$(3) $$(FUZZ_CFLAGS) $$($(1)_DEFS) $$(if $$(filter $$(FUZZ_COVERAGE),$$(<F)),$$($(4))) -MMD -MP -c $$< -o $$@
$$(FZ_$(1)_$(2))/fz/%.o: tests/fuzz/%.c $$(FZ_$(1)_$(2))/cflags | $(if $(filter lf,$(2)),clang-deps)
	@mkdir -p $$(@D)
	$(3) $$(FUZZ_CFLAGS) $$($(1)_DEFS) $$($(4)) -MMD -MP -c $$< -o $$@
$$(FZ_$(1)_$(2))/$(7): $$(FZ_$(1)_$(2)_OBJS)
	$(3) $$($(5)) -o $$@ $$^ -lm
FUZZ_BINS += $$(FZ_$(1)_$(2))/$(7)
-include $$(FZ_$(1)_$(2)_OBJS:.o=.d)
endef
FUZZ_BINS :=
$(foreach p,float double,$(eval $(call fuzz_variant,$(p),lf,clang,FZ_LF_CFLAGS,FZ_LF_LDFLAGS,,fuzz_bus)))
$(foreach p,float double,$(eval $(call fuzz_variant,$(p),drv,$(CC),FZ_DRV_CFLAGS,FZ_DRV_LDFLAGS,tests/fuzz/driver.c,driver)))

fuzz-build: $(FUZZ_BINS)

# $(1) libFuzzer seconds in total, $(2) random inputs per precision, $(3) corpus name, $(4) 1 to
# start that corpus empty. The seeds are written afresh (real traffic of every configuration,
# tests/fuzz/driver.c); what libFuzzer adds to them stays in $(FUZZ_DIR)/$(3)-* (make fuzz keeps
# its corpus across runs; fuzz-short starts afresh, so that its run time does not grow with the
# corpus: libFuzzer first runs every input it has), crashes go to $(FUZZ_DIR)/artifacts/. The libFuzzer log is shown in full
# only on failure. -timeout (per input) only catches hangs: an input takes well under a second, and a
# loaded machine must not make one fail.
define fuzz_run
	@set -e; cd "$(CURDIR)"; mkdir -p $(FUZZ_DIR)/seeds $(FUZZ_DIR)/artifacts; \
	$(FUZZ_DIR)/float-drv/driver --write-seeds $(FUZZ_DIR)/seeds 2>/dev/null; \
	for p in float double; do \
	    echo "fuzz: random driver, $(CC) + ASan/UBSan, $$p, $(2) inputs (seed $(FUZZ_SEED))"; \
	    $(SAN_ENV) $(FUZZ_DIR)/$$p-drv/driver --seed $(FUZZ_SEED) --random $(2) \
	        >$(FUZZ_DIR)/random-$$p.log 2>&1 || { cat $(FUZZ_DIR)/random-$$p.log; echo "fuzz: FAILED ($$p random driver)" >&2; exit 1; }; \
	    grep '^fuzz_bus' $(FUZZ_DIR)/random-$$p.log; \
	done; \
	for p in float double; do \
	    if [ "$(4)" = 1 ]; then rm -rf $(FUZZ_DIR)/$(3)-$$p; fi; \
	    mkdir -p $(FUZZ_DIR)/$(3)-$$p; \
	    echo "fuzz: libFuzzer, clang + ASan/UBSan, $$p, $$(( $(1) / 2 )) s"; \
	    $(SAN_ENV) $(FUZZ_DIR)/$$p-lf/fuzz_bus -max_total_time=$$(( $(1) / 2 )) -max_len=4096 -timeout=600 \
	        -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix=$(FUZZ_DIR)/artifacts/$$p- \
	        $(FUZZ_DIR)/$(3)-$$p $(FUZZ_DIR)/seeds >$(FUZZ_DIR)/libfuzzer-$$p.log 2>&1 \
	        || { cat $(FUZZ_DIR)/libfuzzer-$$p.log; echo "fuzz: FAILED ($$p libFuzzer; the input is in $(FUZZ_DIR)/artifacts/)" >&2; exit 1; }; \
	    grep -E '^fuzz_bus|^Done|stat::number_of_executed_units|stat::peak_rss_mb' $(FUZZ_DIR)/libfuzzer-$$p.log; \
	    grep -E 'cov: [0-9]+' $(FUZZ_DIR)/libfuzzer-$$p.log | tail -n 1; \
	done
endef

fuzz: $(FUZZ_BINS)
	$(call fuzz_run,$(FUZZ_S),$(FUZZ_N),corpus,0)

fuzz-short: $(FUZZ_BINS)
	$(call fuzz_run,$(FUZZ_TEST_S),$(FUZZ_TEST_N),short,1)

# ---------------------------------------------------------------------------
# Static analysis.
# cppcheck with the MISRA C:2012 addon (Debian's cppcheck ships it): every finding must be covered
# by a justified deviation in tools/misra_deviations.txt, and every deviation must still cover a
# finding (tools/check_misra.py). cppcheck caches its results in $(BUILD)/misra.
MISRA_SRCS = $(SRC_DIR) $(PORT_COMMON_DIR)
misra:
	@tools/ensure_apt.sh cppcheck python3
	$(PYTHON) tools/check_misra.py --build-dir $(BUILD)/misra -I $(INC_DIR) -I $(SRC_DIR) $(MISRA_SRCS)

# gcc's static analyzer over the library and the node loop, float and double, at the build's own
# flags (-Werror: any diagnostic fails). One stamp per file, so only changed files are analysed again.
ANALYZER_CC ?= gcc
define analyzer_variant
AN_$(1)_OK := $$(patsubst $(SRC_DIR)/%.c,$(BUILD)/analyzer/$(1)/%.ok,$$(SRCS)) \
              $$(patsubst $(PORT_COMMON_DIR)/%.c,$(BUILD)/analyzer/$(1)/node/%.ok,$$(PORT_COMMON_SRCS))
$(BUILD)/analyzer/$(1)/%.ok: $(SRC_DIR)/%.c $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(ANALYZER_CC) $$(HOST_CFLAGS) $$($(1)_DEFS) -fanalyzer -MMD -MP -MT $$@ -MF $$(@:.ok=.d) -c $$< -o $$(@:.ok=.o)
	@touch $$@
$(BUILD)/analyzer/$(1)/node/%.ok: $(PORT_COMMON_DIR)/%.c $$($(1)_DIR)/cflags
	@mkdir -p $$(@D)
	$$(ANALYZER_CC) $$(HOST_CFLAGS) $$($(1)_DEFS) -fanalyzer -MMD -MP -MT $$@ -MF $$(@:.ok=.d) -c $$< -o $$(@:.ok=.o)
	@touch $$@
-include $$(AN_$(1)_OK:.ok=.d)
endef
$(eval $(call analyzer_variant,float))
$(eval $(call analyzer_variant,double))

analyzer: $(AN_float_OK) $(AN_double_OK)
	@echo "analyzer: $(ANALYZER_CC) -fanalyzer: no diagnostics in $(words $(AN_float_OK)) files, float and double"

# ---------------------------------------------------------------------------
# Mutation check (tools/mutants.py, list tools/mutants.toml): each mutant alone in a scratch copy
# of the tree ($(BUILD)/mutants/tree; the working tree is never touched), the float Unity tests
# run against it; every mutant must be killed. check-mutants only checks that every snippet still
# occurs exactly once (fast, in make check), so that a change of the code cannot retire a mutant
# silently.
mutants: unity
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(PYTHON) tools/mutants.py --tree $(BUILD)/mutants/tree

check-mutants:
	@command -v $(PYTHON) >/dev/null 2>&1 || tools/ensure_apt.sh python3
	$(PYTHON) tools/mutants.py --check
