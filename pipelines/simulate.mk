# Simulate campaigns: one folder per campaign config, rebuilt when its config, the test field or
# the simulator changes.   make -f pipelines/simulate.mk OUT=out/sim CAMPAIGNS="t1 t2" -j2
OUT ?= out/sim
BIN ?= target/release
CAMPAIGNS ?= t1 t2 t1r t2r t3 t3r
CONFIGS ?= configs/campaigns

.PHONY: all
all: $(foreach c,$(CAMPAIGNS),$(OUT)/$(c)/campaign.toml)

$(OUT)/%/campaign.toml: $(CONFIGS)/%.toml configs/testfield.toml $(BIN)/simulate
	$(BIN)/simulate --config $< --out $(OUT)/$* --force --quiet
