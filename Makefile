# nlos — batch offline positioning toolkit. `make test` is the README's test command (.ci/run calls it).
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
CARGO ?= cargo
BIN := target/release
CAMPAIGNS := t1 t2 t1r t2r t3 t3r
DEMO := out/demo

.PHONY: all build test lint fmt demo recorded generalize bench bench-instructions crosscheck clean

all: build

build:
	$(CARGO) build --release --bins

## the whole test suite: formatting, lints, unit, property and end-to-end tests
test:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --all-targets -- -D warnings
	$(CARGO) test --release --workspace

lint:
	$(CARGO) clippy --release --all-targets -- -D warnings

fmt:
	$(CARGO) fmt --all

## the main job on the embedded default campaigns: simulate, sync, milps-extract, fuse and evaluate t1 … t3r into out/demo/<campaign>/
demo: build
	@mkdir -p $(DEMO)
	@start=$$(date +%s%N); \
	$(MAKE) --no-print-directory -j2 -f pipelines/campaign.mk OUT=$(DEMO) BIN=$(BIN) CAMPAIGNS="$(CAMPAIGNS)" STATIC=static all; \
	end=$$(date +%s%N); \
	pipelines/demo-report.sh $(DEMO) $(CAMPAIGNS) > $(DEMO)/report.md.tmp && mv $(DEMO)/report.md.tmp $(DEMO)/report.md; \
	{ head -n 1 $(DEMO)/t1/eval/summary.csv; for c in $(CAMPAIGNS); do tail -n +2 $(DEMO)/$$c/eval/summary.csv; done; } > $(DEMO)/summary.csv.tmp && mv $(DEMO)/summary.csv.tmp $(DEMO)/summary.csv; \
	ms=$$(( (end - start) / 1000000 )); \
	printf 'demo: %s written in %d.%03d s (wall time)\n' "$(DEMO)" $$((ms / 1000)) $$((ms % 1000)) >&2

## the recorded campaigns of ../shared/recorded (another chain's, no truth): copied into out/recorded/,
## the whole chain run on them, out/recorded/report.md with each campaign's MQA table
SHARED ?= ../shared
RECORDED := rec1r rec2 rec3
recorded: build
	@rm -rf out/recorded && mkdir -p out/recorded
	cp -r $(addprefix $(SHARED)/recorded/,$(RECORDED) testfield.toml) out/recorded/
	chmod -R u+w out/recorded
	$(MAKE) --no-print-directory -j2 -f pipelines/campaign.mk OUT=out/recorded BIN=$(BIN) CAMPAIGNS="$(RECORDED)" all
	pipelines/demo-report.sh out/recorded $(RECORDED) > out/recorded/report.md.tmp && mv out/recorded/report.md.tmp out/recorded/report.md
	@echo "recorded: out/recorded/report.md" >&2

## varied campaigns (docs/generalize.md): N per route simulated with simulate --vary, the chain run
## without truth, evaluated afterwards; out/generalize/table.md with median, p90 and max per run
N ?= 20
generalize: build
	pipelines/generalize.sh $(N) out/generalize

## timings (docs/benchmarks.md; fuse needs make demo first): the simulator, one fuse call with and without
## the kept start search, allan against allantools (installed into out/bench/allan/venv),
## and the chain on a 10-hour campaign (wall time, the median of three runs, and peak RSS per tool)
bench: build
	pipelines/bench-simulate.sh
	pipelines/bench-fuse.sh $(DEMO)/t2
	pipelines/bench-allan.sh
	LONG_RUNS=3 pipelines/bench-long.sh 10 out/bench-long

## instructions per tool of make demo's pipeline under valgrind (about 10 minutes); with
## BEFORE=<folder of an earlier build's tools>, both builds side by side and their ratios
bench-instructions: build
	BEFORE="$(BEFORE)" pipelines/bench-instructions.sh out/bench-instructions

## agreement with Python peers, installed into virtual environments under out/ (not part of make test)
crosscheck: build
	pipelines/crosscheck-evo.sh
	pipelines/check-kalibr.sh
	pipelines/crosscheck-filterpy.sh
	pipelines/bench-allan.sh

clean:
	rm -rf out
