# torsiond — one hand-written Makefile. `make` builds build/torsion;
# `make check` installs missing packages, builds, and runs every test
# (plain, ASan+UBSan and TSan builds of the unit tests, then the CLI, web and API tests).

CC      ?= cc
BUILD   := build
WARN    := -Wall -Wextra -Wpedantic -Wshadow -Werror
CFLAGS  ?= -O2 -g
CFLAGS  += -std=c17 $(WARN) -D_XOPEN_SOURCE=700 -MMD -MP -I. -I$(BUILD)/gen
# FFTW (monitor/spectrum.c): pkg-config's flags, -lfftw3 where pkg-config is missing
FFTW_LIBS := $(shell pkg-config --libs fftw3 2>/dev/null || echo -lfftw3)
LDLIBS  := -llapacke -llapack -lblas -lcjson -lsqlite3 -lmicrohttpd -lmosquitto $(FFTW_LIBS) -lpthread -lm
SANFLAGS := -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
TSANFLAGS := -O1 -g -fsanitize=thread
# how the sanitized tests run: stop at the first report, leaks included
ASAN_ENV := ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1
TSAN_ENV := TSAN_OPTIONS=halt_on_error=1
# the tests of the modules that share state between threads, also run under ThreadSanitizer
TSAN_TESTS := $(addprefix $(BUILD)/tsan/tests/,test_engine test_source test_source_rig test_rig test_udp test_cmdout test_writer test_monitor test_watch test_mqtt test_mqttd test_cm test_ring test_log)

LIB_SRC  := $(wildcard common/*.c model/*.c control/*.c storage/*.c api/*.c ingest/*.c monitor/*.c) $(filter-out daemon/main.c,$(wildcard daemon/*.c))
GEN_SRC  := $(BUILD)/gen/plant_reference_json.c
CLI_SRC  := $(wildcard cli/*.c)
TEST_SRC := $(wildcard tests/unit/test_*.c)
BENCH_SRC := $(wildcard bench/*.c)

LIB_OBJ  := $(LIB_SRC:%.c=$(BUILD)/obj/%.o) $(BUILD)/obj/gen/plant_reference_json.o
TSAN_OBJ := $(LIB_SRC:%.c=$(BUILD)/tsan/%.o) $(BUILD)/tsan/gen/plant_reference_json.o
ASAN_OBJ := $(LIB_SRC:%.c=$(BUILD)/asan/%.o) $(BUILD)/asan/gen/plant_reference_json.o
TESTS    := $(TEST_SRC:tests/unit/%.c=$(BUILD)/tests/%)
ASAN_TESTS := $(TEST_SRC:tests/unit/%.c=$(BUILD)/asan/tests/%)
BENCHES  := $(BENCH_SRC:bench/%.c=$(BUILD)/bench/%)
# fuzz targets (tests/fuzz/fuzz_NAME.c): replayed under ASan+UBSan by make check,
# run under libFuzzer (clang) by make fuzz
FUZZ_NAMES := $(patsubst tests/fuzz/fuzz_%.c,%,$(wildcard tests/fuzz/fuzz_*.c))
FUZZ_REPLAY := $(FUZZ_NAMES:%=$(BUILD)/fuzz-replay/fuzz_%)
CLANG   ?= clang
FUZZ_SECONDS ?= 60
FUZZ_CFLAGS := -O1 -g -std=c17 $(WARN) -D_XOPEN_SOURCE=700 -MMD -MP -I. -I$(BUILD)/gen \
               -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
FUZZ_OBJ := $(LIB_SRC:%.c=$(BUILD)/fuzz/obj/%.o) $(BUILD)/fuzz/obj/gen/plant_reference_json.o

.PHONY: all install uninstall web check layers untested units unit asan-unit tsan-unit cli-test web-test api-test rules-test fuzz fuzz-replay bench deps format clean run calibrate validate docs
all: $(BUILD)/torsion $(if $(wildcard daemon/main.c),$(BUILD)/torsiond)

deps:
	@scripts/deps.sh build

# each layer includes only what docs/architecture.md allows it
layers:
	@sh scripts/layers.sh

# every public function named by a unit test, or listed with its integration test
# in tests/untested.allow
untested:
	@sh scripts/untested.sh

$(GEN_SRC): plants/pulverizer.json scripts/embed.sh
	@mkdir -p $(@D)
	scripts/embed.sh plant_reference_json $< > $@

$(BUILD)/obj/gen/%.o: $(BUILD)/gen/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/asan/gen/%.o: $(BUILD)/gen/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(SANFLAGS) -c $< -o $@
$(BUILD)/asan/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(SANFLAGS) -c $< -o $@

# rebuilt from scratch: an archive keeps members whose source is gone
$(BUILD)/tsan/gen/%.o: $(BUILD)/gen/%.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(TSANFLAGS) -c $< -o $@
$(BUILD)/tsan/%.o: %.c
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(TSANFLAGS) -c $< -o $@
$(BUILD)/tsan/libtorsion.a: $(TSAN_OBJ)
	@rm -f $@
	$(AR) rcs $@ $^
$(BUILD)/tsan/tests/%: $(BUILD)/tsan/tests/unit/%.o $(BUILD)/tsan/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(TSANFLAGS) $^ -lcmocka $(LDLIBS) -o $@

$(BUILD)/libtorsion.a: $(LIB_OBJ)
	@rm -f $@
	$(AR) rcs $@ $^
$(BUILD)/asan/libtorsion.a: $(ASAN_OBJ)
	@rm -f $@
	$(AR) rcs $@ $^

$(BUILD)/torsion: $(CLI_SRC:%.c=$(BUILD)/obj/%.o) $(BUILD)/libtorsion.a
	$(CC) $(CFLAGS) $^ $(LDLIBS) -o $@

$(BUILD)/torsiond: $(BUILD)/obj/daemon/main.o $(BUILD)/libtorsion.a
	$(CC) $(CFLAGS) $^ $(LDLIBS) -o $@

# the rig's controller offline, for tests/cli/test_rig_replay.sh; the rig's UDP loop, for bench/latency.sh
$(BUILD)/tools/udp_latency: $(BUILD)/obj/bench/rig/udp_latency.o
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $^ -lpthread -lm -o $@
$(BUILD)/tools/ctl_offline: $(BUILD)/obj/tests/tools/ctl_offline.o $(BUILD)/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $^ $(LDLIBS) -o $@
$(BUILD)/tests/%: $(BUILD)/obj/tests/unit/%.o $(BUILD)/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $^ -lcmocka $(LDLIBS) -o $@
$(BUILD)/asan/tests/%: $(BUILD)/asan/tests/unit/%.o $(BUILD)/asan/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(SANFLAGS) $^ -lcmocka $(LDLIBS) -o $@

$(BUILD)/fuzz-replay/fuzz_%: $(BUILD)/asan/tests/fuzz/fuzz_%.o $(BUILD)/asan/tests/fuzz/replay.o $(BUILD)/asan/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $(SANFLAGS) $^ $(LDLIBS) -o $@

$(BUILD)/fuzz/obj/gen/%.o: $(BUILD)/gen/%.c
	@mkdir -p $(@D)
	$(CLANG) $(FUZZ_CFLAGS) -c $< -o $@
$(BUILD)/fuzz/obj/%.o: %.c
	@mkdir -p $(@D)
	$(CLANG) $(FUZZ_CFLAGS) -c $< -o $@
$(BUILD)/fuzz/libtorsion.a: $(FUZZ_OBJ)
	@rm -f $@
	$(AR) rcs $@ $^
$(BUILD)/fuzz/fuzz_%: $(BUILD)/fuzz/obj/tests/fuzz/fuzz_%.o $(BUILD)/fuzz/libtorsion.a
	$(CLANG) $(FUZZ_CFLAGS) -fsanitize=fuzzer $^ $(LDLIBS) -o $@

$(BUILD)/bench/%: $(BUILD)/obj/bench/%.o $(BUILD)/libtorsion.a
	@mkdir -p $(@D)
	$(CC) $(CFLAGS) $^ $(LDLIBS) -o $@

# every unit test binary (plain, ASan+UBSan, TSan) as its own job, UNIT_JOBS at once: the
# tests mostly wait (deadlines, threads, a broker), 8 s of CPU in 39 s for the plain ones, so
# running them side by side takes the wall time of the longest few. Each one's output is
# kept in build/ut/NAME.KIND.log and printed whole when it ends; the slowest go first.
UNIT_JOBS ?= 3
UNIT_SLOW := asan.test_writer asan.test_api tsan.test_writer tsan.test_monitor asan.test_engine \
             plain.test_api plain.test_writer tsan.test_engine asan.test_monitor plain.test_engine
UNIT_ALL  := $(TESTS:$(BUILD)/tests/%=plain.%) $(ASAN_TESTS:$(BUILD)/asan/tests/%=asan.%) \
             $(TSAN_TESTS:$(BUILD)/tsan/tests/%=tsan.%)
UNIT_ORDER := $(filter $(UNIT_ALL),$(UNIT_SLOW)) $(filter-out $(UNIT_SLOW),$(UNIT_ALL))
units: $(TESTS) $(ASAN_TESTS) $(TSAN_TESTS)
	@mkdir -p $(BUILD)/ut; rm -f $(BUILD)/ut/*.ok
	@$(MAKE) --no-print-directory -j$(UNIT_JOBS) $(UNIT_ORDER:%=$(BUILD)/ut/%.ok)
$(BUILD)/ut/%.ok:
	@k=$$(echo $* | cut -d. -f1); t=$$(echo $* | cut -d. -f2-); \
	case $$k in plain) b=$(BUILD)/tests/$$t;; asan) b=$(BUILD)/asan/tests/$$t;; tsan) b=$(BUILD)/tsan/tests/$$t;; esac; \
	s=$$(date +%s); \
	if $(ASAN_ENV) $(TSAN_ENV) $$b >$(BUILD)/ut/$*.log 2>&1; then rc=0; else rc=$$?; fi; \
	{ echo "== $$b ($$k)"; [ $$rc = 0 ] && tail -1 $(BUILD)/ut/$*.log || cat $(BUILD)/ut/$*.log; \
	  echo "== $$b ($$k): $$(( $$(date +%s) - s )) s$$([ $$rc = 0 ] || echo ", FAILED (exit $$rc)")"; }; \
	[ $$rc = 0 ] && touch $@
unit: $(TESTS)
	@set -e; for t in $(TESTS); do echo "== $$t"; $$t; done
tsan-unit: $(TSAN_TESTS)
	@set -e; for t in $(TSAN_TESTS); do echo "== $$t (tsan)"; $(TSAN_ENV) $$t; done
asan-unit: $(ASAN_TESTS)
	@set -e; for t in $(ASAN_TESTS); do echo "== $$t (asan+ubsan)"; \
	  $(ASAN_ENV) $$t; done
# the scripts: one main lane, in which the daemons' timing is checked, one script at a
# time; beside its first two (test_alarms and test_faults mostly wait on real time: 18 and
# 24 % of the 2 cores), a side lane of the offline tools and the short daemon scripts, which
# check no timing (about 45 s). CLI_JOBS=2 instead runs any two at once (228 s instead of about
# 300 s), but two loaded daemons side by side missed timing bounds (a readiness wait, a
# watchdog poll), so make check keeps the main lane alone. Each script's output is kept in
# build/cli/NAME.log and printed whole when it ends, with its time.
CLI_JOBS  ?= 1
CLI_FIRST := test_alarms test_faults test_durability test_cm test_fleet test_daemon test_rig
CLI_SIDE  := test_design test_eigen test_fatigue test_simulate test_spectrum test_control \
             test_man test_install test_upgrade test_backup test_reload test_systemd test_run
CLI_ALL   := $(patsubst tests/cli/%.sh,%,$(wildcard tests/cli/test_*.sh))
CLI_ORDER := $(filter $(CLI_ALL),$(CLI_FIRST)) $(filter-out $(CLI_FIRST),$(CLI_ALL))
CLI_MAIN  := $(filter-out $(CLI_SIDE),$(CLI_ORDER))
CLI_SIDE_ON := $(filter $(CLI_ALL),$(CLI_SIDE))
cli-test: $(BUILD)/torsion $(BUILD)/torsiond $(BUILD)/tools/ctl_offline
	@mkdir -p $(BUILD)/cli; rm -f $(BUILD)/cli/*.ok
	@if [ "$(CLI_JOBS)" = 1 ]; then \
	  $(MAKE) --no-print-directory $(CLI_SIDE_ON:%=$(BUILD)/cli/%.ok) & side=$$!; \
	  $(MAKE) --no-print-directory $(CLI_MAIN:%=$(BUILD)/cli/%.ok); rc=$$?; \
	  wait $$side || rc=1; exit $$rc; \
	else $(MAKE) --no-print-directory -j$(CLI_JOBS) $(CLI_ORDER:%=$(BUILD)/cli/%.ok); fi
$(BUILD)/cli/%.ok:
	@s=$$(date +%s); \
	if TORSION=$(BUILD)/torsion sh tests/cli/$*.sh >$(BUILD)/cli/$*.log 2>&1; then rc=0; else rc=$$?; fi; \
	{ echo "== tests/cli/$*.sh"; cat $(BUILD)/cli/$*.log; \
	  echo "== tests/cli/$*.sh: $$(( $$(date +%s) - s )) s$$([ $$rc = 0 ] || echo ", FAILED (exit $$rc)")"; } \
	  >$(BUILD)/cli/$*.out; cat $(BUILD)/cli/$*.out; \
	[ $$rc = 0 ] && touch $@
# every seed input and every crash reproducer found so far, through each fuzz
# target under ASan+UBSan (seconds; no clang needed)
fuzz-replay: $(FUZZ_REPLAY)
	@set -e; for n in $(FUZZ_NAMES); do \
	  $(BUILD)/fuzz-replay/fuzz_$$n tests/fuzz/corpus/$$n $$([ -d tests/fuzz/crashes/$$n ] && echo tests/fuzz/crashes/$$n); done
# each fuzz target under libFuzzer for FUZZ_SECONDS (default 60); new inputs land in
# build/fuzz/work/NAME, crashes in build/fuzz/crashes/NAME (copy a reproducer into
# tests/fuzz/crashes/NAME/ once it is fixed); installs clang if missing
fuzz:
	@scripts/deps.sh fuzz
	@$(MAKE) --no-print-directory $(FUZZ_NAMES:%=$(BUILD)/fuzz/fuzz_%)
	@set -e; for n in $(FUZZ_NAMES); do mkdir -p $(BUILD)/fuzz/work/$$n $(BUILD)/fuzz/crashes/$$n; \
	  echo "== fuzz_$$n for $(FUZZ_SECONDS) s"; \
	  $(BUILD)/fuzz/fuzz_$$n -max_total_time=$(FUZZ_SECONDS) -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)/fuzz/crashes/$$n/ $(BUILD)/fuzz/work/$$n tests/fuzz/corpus/$$n 2>$(BUILD)/fuzz/$$n.log || \
	    { tail -40 $(BUILD)/fuzz/$$n.log; echo "fuzz_$$n: crash, reproducer in $(BUILD)/fuzz/crashes/$$n"; exit 1; }; \
	  grep -E 'stat::number_of_executed_units|stat::new_units_added' $(BUILD)/fuzz/$$n.log; done

# the dashboard in Debian's Chromium, driven by playwright-core (tests/web)
web-test: $(BUILD)/torsiond
	@echo "== tests/web/test_dashboard.sh"; TORSIOND=$(BUILD)/torsiond sh tests/web/test_dashboard.sh

# docs/openapi.yaml: Redocly's lint, and its paths and methods against the server's (tests/api)
api-test: $(BUILD)/torsiond
	@echo "== tests/api/test_openapi.sh"; TORSIOND=$(BUILD)/torsiond sh tests/api/test_openapi.sh

check:
	@scripts/deps.sh check
	@sh scripts/layers.sh
	@sh scripts/untested.sh
	@mkdir -p $(BUILD); sh scripts/npm-ci.sh >$(BUILD)/npm-ci.log 2>&1 & npm=$$!; \
	  $(MAKE) --no-print-directory -j$$(nproc 2>/dev/null || echo 2) all $(TESTS) $(ASAN_TESTS) $(TSAN_TESTS) $(FUZZ_REPLAY); \
	  rc=$$?; wait $$npm || { echo "npm-ci failed (the tests that need it retry):"; cat $(BUILD)/npm-ci.log; }; exit $$rc
	@$(MAKE) --no-print-directory units fuzz-replay rules-test cli-test web-test api-test

# the alerting rules shipped for Prometheus, against their unit tests (promtool:
# Debian's prometheus package, which deps.sh check installs)
rules-test:
	@if command -v promtool >/dev/null 2>&1; then echo "== docs/prometheus (promtool)"; \
	  promtool check rules docs/prometheus/torsiond.rules.yml && \
	  promtool test rules docs/prometheus/torsiond.rules.test.yml; \
	else echo "rules-test: promtool missing (scripts/deps.sh check installs it)"; fi

bench: $(BENCHES) $(BUILD)/torsiond $(BUILD)/torsion $(BUILD)/tools/udp_latency
	@scripts/deps.sh bench
	@set -e; for b in $(BENCHES); do echo "== $$b"; $$b; done
	sh bench/startup.sh $(BUILD)/torsiond
	sh bench/daemon.sh $(BUILD)/torsiond
	sh bench/cm.sh $(BUILD)/torsiond
	sh bench/ingest.sh $(BUILD)/torsion $(BUILD)/torsiond
	sh bench/latency.sh $(BUILD)/torsion $(BUILD)/torsiond $(BUILD)/tools/udp_latency

# builds and starts torsiond on the reference drive (semi-active control) on
# 127.0.0.1:$(PORT) with the database $(DB); creates var/tokens (one random rw
# token, mode 0600) when it is missing and says how to use it. make run PORT=8081 DB=/tmp/t.db
PORT ?= 8080
DB   ?= var/torsiond.db
RUN_TOKENS := var/tokens

# make install: PREFIX (default /usr/local) and DESTDIR (a staging root, as packagers use);
# make uninstall removes exactly the files install put (docs/operations.md, "Install").
# The configuration goes to $(SYSCONFDIR)/torsiond (default /etc, where the units look)
# unless one is there already; the example is always in $(DOCDIR)/examples.
PREFIX      ?= /usr/local
BINDIR      ?= $(PREFIX)/bin
SBINDIR     ?= $(PREFIX)/sbin
DATADIR     ?= $(PREFIX)/share
MANDIR      ?= $(DATADIR)/man
DOCDIR      ?= $(DATADIR)/doc/torsiond
WEBDIR      ?= $(DATADIR)/torsiond/web
SYSCONFDIR  ?= /etc
UNITDIR     ?= $(PREFIX)/lib/systemd/system
SYSUSERSDIR ?= $(PREFIX)/lib/sysusers.d
TMPFILESDIR ?= $(PREFIX)/lib/tmpfiles.d
INSTALL     ?= install
WEB_FILES := index.html app.js style.css uPlot.iife.min.js uPlot.min.css
DOC_FILES := README.md $(wildcard docs/*.md) docs/openapi.yaml
FIG_FILES := $(wildcard docs/figures/*.png)
MAN_PAGES := man/torsion.1 man/torsiond.conf.5 man/torsiond.8
UNITS     := systemd/torsiond.service systemd/torsiond@.service
# the sources name the default paths; an install names its own
SUBST := s|/usr/local/sbin|$(SBINDIR)|g; s|/usr/local/bin|$(BINDIR)|g; \
         s|/usr/local/share/torsiond/web|$(WEBDIR)|g; s|/usr/local/share/doc/torsiond|$(DOCDIR)|g; \
         s|/usr/local/lib/systemd/system|$(UNITDIR)|g; s|/usr/local/lib/sysusers.d|$(SYSUSERSDIR)|g; \
         s|/usr/local/lib/tmpfiles.d|$(TMPFILESDIR)|g; s|/etc/torsiond|$(SYSCONFDIR)/torsiond|g
# sub SRC DEST MODE: SRC with the paths of this install
sub = echo "install $(1) -> $(2)" && sed -e '$(SUBST)' $(1) >$(2).tmp && chmod $(3) $(2).tmp && \
      mv -f $(2).tmp $(2)

# the dashboard's files (uPlot from npm, scripts/web.sh)
web: $(BUILD)/web/index.html
$(BUILD)/web/index.html: web/index.html web/app.js web/style.css web/package-lock.json scripts/web.sh
	sh scripts/web.sh $(BUILD)/web

install: all $(BUILD)/web/index.html
	$(INSTALL) -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(SBINDIR) $(DESTDIR)$(WEBDIR) \
	  $(DESTDIR)$(MANDIR)/man1 $(DESTDIR)$(MANDIR)/man5 $(DESTDIR)$(MANDIR)/man8 \
	  $(DESTDIR)$(DOCDIR)/examples $(DESTDIR)$(DOCDIR)/figures $(DESTDIR)$(SYSCONFDIR)/torsiond \
	  $(DESTDIR)$(UNITDIR) $(DESTDIR)$(SYSUSERSDIR) $(DESTDIR)$(TMPFILESDIR)
	$(INSTALL) -m 755 $(BUILD)/torsion $(DESTDIR)$(BINDIR)/torsion
	$(INSTALL) -m 755 $(BUILD)/torsiond $(DESTDIR)$(SBINDIR)/torsiond
	$(INSTALL) -m 644 $(WEB_FILES:%=$(BUILD)/web/%) $(DESTDIR)$(WEBDIR)/
	@set -e; for m in $(MAN_PAGES); do s=$${m##*.}; \
	  $(call sub,$$m,$(DESTDIR)$(MANDIR)/man$$s/$${m#man/},644); done
	$(INSTALL) -m 644 $(DOC_FILES) $(DESTDIR)$(DOCDIR)/
	$(if $(FIG_FILES),$(INSTALL) -m 644 $(FIG_FILES) $(DESTDIR)$(DOCDIR)/figures/)
	@$(call sub,systemd/torsiond.conf,$(DESTDIR)$(DOCDIR)/examples/torsiond.conf,644)
	@if [ -e $(DESTDIR)$(SYSCONFDIR)/torsiond/torsiond.conf ]; then \
	  echo "install: $(DESTDIR)$(SYSCONFDIR)/torsiond/torsiond.conf exists: kept (the example is $(DOCDIR)/examples/torsiond.conf)"; \
	else $(call sub,systemd/torsiond.conf,$(DESTDIR)$(SYSCONFDIR)/torsiond/torsiond.conf,644); fi
	@set -e; for u in $(UNITS); do $(call sub,$$u,$(DESTDIR)$(UNITDIR)/$${u#systemd/},644); done
	@$(call sub,systemd/torsiond.sysusers,$(DESTDIR)$(SYSUSERSDIR)/torsiond.conf,644)
	@$(call sub,systemd/torsiond.tmpfiles,$(DESTDIR)$(TMPFILESDIR)/torsiond.conf,644)
	@echo "installed; on the target: systemd-sysusers; systemd-tmpfiles --create; systemctl daemon-reload"

# the configuration only while it is the one install put (unchanged); the directories
# install made only once empty
uninstall:
	rm -f $(DESTDIR)$(BINDIR)/torsion $(DESTDIR)$(SBINDIR)/torsiond
	rm -f $(WEB_FILES:%=$(DESTDIR)$(WEBDIR)/%)
	rm -f $(DESTDIR)$(MANDIR)/man1/torsion.1 $(DESTDIR)$(MANDIR)/man5/torsiond.conf.5 $(DESTDIR)$(MANDIR)/man8/torsiond.8
	rm -f $(addprefix $(DESTDIR)$(DOCDIR)/,$(notdir $(DOC_FILES))) $(addprefix $(DESTDIR)$(DOCDIR)/figures/,$(notdir $(FIG_FILES)))
	@f=$(DESTDIR)$(SYSCONFDIR)/torsiond/torsiond.conf; \
	if [ -e $$f ]; then if sed -e '$(SUBST)' systemd/torsiond.conf | cmp -s - $$f; then rm -f $$f; \
	  else echo "uninstall: $$f was changed: kept"; fi; fi
	rm -f $(DESTDIR)$(DOCDIR)/examples/torsiond.conf
	rm -f $(addprefix $(DESTDIR)$(UNITDIR)/,$(notdir $(UNITS)))
	rm -f $(DESTDIR)$(SYSUSERSDIR)/torsiond.conf $(DESTDIR)$(TMPFILESDIR)/torsiond.conf
	@for d in $(DESTDIR)$(WEBDIR) $(DESTDIR)$(DATADIR)/torsiond $(DESTDIR)$(DOCDIR)/examples \
	  $(DESTDIR)$(DOCDIR)/figures $(DESTDIR)$(DOCDIR) $(DESTDIR)$(SYSCONFDIR)/torsiond; do \
	  [ ! -d $$d ] || rmdir $$d 2>/dev/null || echo "uninstall: $$d is not empty: kept"; done

# make run (PORT, DB and var/tokens: above); the dashboard URL is logged at start
run:
	@scripts/deps.sh build
	@$(MAKE) --no-print-directory all
	@if [ -x scripts/web.sh ]; then scripts/web.sh; fi
	@mkdir -p var $(dir $(DB))
	@sh scripts/run-tokens.sh $(RUN_TOKENS) $(PORT)
	@echo "torsiond: dashboard at http://127.0.0.1:$(PORT)/ (Ctrl-C stops)"
	$(BUILD)/torsiond --db $(DB) --port $(PORT) --token-file $(RUN_TOKENS) --damping semi-active $$([ -f $(BUILD)/web/index.html ] && echo --static-dir $(BUILD)/web)

# the whole validation table against the paper (make check runs its fast rows
# through tests/cli/test_control.sh); exits non-zero while any row fails
validate: $(BUILD)/torsion
	$(BUILD)/torsion validate

# the paper's figures 6-10 and a damping sweep as PNGs in docs/figures/ (CSVs in
# build/figures/), from torsion simulate / eigen runs; installs gnuplot if missing
docs: $(BUILD)/torsion
	@scripts/deps.sh docs
	scripts/figures.sh

calibrate: $(BUILD)/torsion
	$(BUILD)/torsion calibrate --plant plants/pulverizer.json --write plants/pulverizer.json

format:
	clang-format -i $(LIB_SRC) $(CLI_SRC) $(TEST_SRC) $(BENCH_SRC) $(wildcard tests/fuzz/*.c) $(wildcard common/*.h model/*.h control/*.h storage/*.h api/*.h daemon/*.h ingest/*.h monitor/*.h)

clean:
	rm -rf $(BUILD)

.SECONDARY:
-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
