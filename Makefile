# tripwatt - build, test, sanitize, bench.
#
#   make            build bin/tripwatt and bin/tripwattd
#   make test       install missing Debian packages, build, run every Check suite
#   make sanitize   the same suites under ASan + UBSan (build/san)
#   make test-slow  the long runs (wider synthetic sweeps)
#   make bench      benchmarks: lines "bench NAME VALUE UNIT"
#   make run        start the daemon on 127.0.0.1:8080 with ./var/tripwatt.db
#   make deps       install the Debian packages the build needs (root: apt-get)
#   make check-style  reject banned libc calls

BUILD    ?= build
SAN      ?= 0
CC       ?= cc
PKGS     := libmicrohttpd libcjson sqlite3 libcurl libcrypto
PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   := $(shell pkg-config --libs $(PKGS) 2>/dev/null)
CHECK_CFLAGS := $(shell pkg-config --cflags check 2>/dev/null)
CHECK_LIBS   := $(shell pkg-config --libs check 2>/dev/null)

OPT      := -O2
ifeq ($(SAN),1)
OPT      := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all
endif

CFLAGS   ?=
CFLAGS   += -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -Wall -Wextra -Werror \
            -Wshadow -Wstrict-prototypes -Wmissing-prototypes $(OPT) -MMD -MP \
            -Icore -Istorage -Iapi -Iserver -Icli $(PKG_CFLAGS)
LDFLAGS  ?=
ifeq ($(SAN),1)
LDFLAGS  += -fsanitize=address,undefined
endif
LDLIBS   := $(PKG_LIBS) -lpthread -lm

CORE_SRC    := $(wildcard core/*.c)
STORAGE_SRC := $(wildcard storage/*.c)
API_SRC     := $(wildcard api/*.c)
SERVER_SRC  := $(wildcard server/*.c)
CLI_SRC     := $(wildcard cli/*.c)
TEST_SRC    := $(wildcard tests/test_*.c)
SLOW_SRC    := $(wildcard tests/slow_*.c)
BENCH_SRC   := $(wildcard bench/bench_*.c)
TESTLIB_SRC := $(wildcard tests/support/*.c)

obj = $(patsubst %.c,$(BUILD)/obj/%.o,$(1))

CORE_LIB    := $(BUILD)/libtwcore.a
STORAGE_LIB := $(BUILD)/libtwstorage.a
API_LIB     := $(BUILD)/libtwapi.a
SERVER_OBJ  := $(call obj,$(SERVER_SRC))
# server/main.c holds main(); everything else in server/ is linkable into tests
SERVER_LIB_OBJ := $(filter-out $(BUILD)/obj/server/main.o,$(SERVER_OBJ))
SERVER_LIB  := $(BUILD)/libtwserver.a
TESTLIB_OBJ := $(call obj,$(TESTLIB_SRC))

BIN_CLI     := bin/tripwatt
BIN_DAEMON  := $(if $(SERVER_SRC),bin/tripwattd,)
ifneq ($(BUILD),build)
BIN_CLI     := $(BUILD)/bin/tripwatt
BIN_DAEMON  := $(if $(SERVER_SRC),$(BUILD)/bin/tripwattd,)
endif

TEST_BINS   := $(patsubst tests/%.c,$(BUILD)/tests/%,$(TEST_SRC))
SLOW_BINS   := $(patsubst tests/%.c,$(BUILD)/tests/%,$(SLOW_SRC))
BENCH_BINS  := $(patsubst bench/%.c,$(BUILD)/bench/%,$(BENCH_SRC))

.PHONY: all deps test test-slow sanitize bench run clean check-style test-build
all: $(BIN_CLI) $(BIN_DAEMON)

# The simulator is the hot path: -O3 there (measured with make bench: 2.8x
# the road-load floor instead of 3.05x at -O2).
ifneq ($(SAN),1)
$(BUILD)/obj/core/sim.o: CFLAGS += -O3
endif

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@

$(CORE_LIB): $(call obj,$(CORE_SRC))
	@mkdir -p $(dir $@)
	$(AR) rcs $@ $^
# migrations/*.sql embedded into the storage library (bin/tripwattd runs from any cwd)
MIGRATIONS  := $(sort $(wildcard migrations/*.sql))
MIGRATIONS_C := $(BUILD)/gen/store_migrations_data.c
$(MIGRATIONS_C): $(MIGRATIONS) storage/gen_migrations.sh
	@mkdir -p $(dir $@)
	sh storage/gen_migrations.sh $(MIGRATIONS) > $@.tmp && mv $@.tmp $@
$(BUILD)/obj/gen/store_migrations_data.o: $(MIGRATIONS_C)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(STORAGE_LIB): $(call obj,$(STORAGE_SRC)) $(if $(STORAGE_SRC),$(BUILD)/obj/gen/store_migrations_data.o)
	@mkdir -p $(dir $@)
	$(AR) rcs $@ $^
$(API_LIB): $(call obj,$(API_SRC))
	@mkdir -p $(dir $@)
	$(AR) rcs $@ $^
$(SERVER_LIB): $(SERVER_LIB_OBJ)
	@mkdir -p $(dir $@)
	$(AR) rcs $@ $^

ALL_LIBS := $(if $(SERVER_LIB_OBJ),$(SERVER_LIB)) $(if $(API_SRC),$(API_LIB)) \
            $(if $(STORAGE_SRC),$(STORAGE_LIB)) $(CORE_LIB)

$(BIN_CLI): $(call obj,$(CLI_SRC)) $(CORE_LIB)
	@mkdir -p $(dir $@)
	$(CC) $(LDFLAGS) -o $@ $^ $(LDLIBS)

$(BIN_DAEMON): $(SERVER_OBJ) $(ALL_LIBS)
	@mkdir -p $(dir $@)
	$(CC) $(LDFLAGS) -o $@ $(SERVER_OBJ) $(filter-out $(SERVER_LIB),$(ALL_LIBS)) $(LDLIBS)

$(BUILD)/tests/%: tests/%.c $(TESTLIB_OBJ) $(ALL_LIBS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(CHECK_CFLAGS) -Itests/support -o $@ $< $(TESTLIB_OBJ) $(ALL_LIBS) \
	    $(LDFLAGS) $(LDLIBS) $(CHECK_LIBS)

$(BUILD)/bench/%: bench/%.c $(TESTLIB_OBJ) $(ALL_LIBS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Itests/support -o $@ $< $(TESTLIB_OBJ) $(ALL_LIBS) $(LDFLAGS) $(LDLIBS)

deps:
	@sh .ci/deps.sh

test-build: all $(TEST_BINS)

# Each suite runs from the project root with the built binaries in TW_BIN_DIR.
test: deps
	@$(MAKE) --no-print-directory test-build
	@sh tests/run.sh "$(dir $(BIN_CLI))" $(TEST_BINS)

test-slow: deps
	@$(MAKE) --no-print-directory all $(SLOW_BINS)
	@sh tests/run.sh "$(dir $(BIN_CLI))" $(SLOW_BINS)

sanitize: deps
	@$(MAKE) --no-print-directory BUILD=build/san SAN=1 test-build
	@ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	    CK_TIMEOUT_MULTIPLIER=10 sh tests/run.sh build/san/bin/ \
	    $(patsubst $(BUILD)/%,build/san/%,$(TEST_BINS))

bench: deps all $(BENCH_BINS)
	@for b in $(BENCH_BINS); do TW_BIN_DIR=bin/ $$b || exit 1; done

run: deps all
	@sh server/run.sh

check-style:
	@! grep -nE '\b(sprintf|strcpy|strcat|atoi|atol|strtok|gets)\s*\(' \
	    $(CORE_SRC) $(STORAGE_SRC) $(API_SRC) $(SERVER_SRC) $(CLI_SRC) || \
	    (echo "check-style: banned call above" && false)

clean:
	rm -rf build bin

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
