# The campaign pipeline as make rules with real file dependencies: each product is rebuilt only when
# what it is made from changed, and several campaigns run in parallel (make -j2).
#   make -f pipelines/campaign.mk OUT=out/sim CAMPAIGNS="t1 t2" -j2
# Products per campaign (CONTRACT.md): campaign.toml, raw/, truth/ (simulate), synced/ (sync),
# milps/cycles.parquet and milps/kappa.csv (milps-extract), fuse/{dr,dr+baro,strapdown}.parquet
# (fuse), eval/summary.csv (evaluate), baselines/baselines.parquet (baseline-lsq, four-tag campaigns).
OUT ?= out/sim
BIN ?= target/release
CAMPAIGNS ?= t1 t2 t1r t2r t3 t3r
CONFIGS ?= configs/campaigns

.PHONY: all
# every product is kept (make would delete the intermediate ones of pattern chains)
.SECONDARY:
# campaigns with the four-tag rectangle (route 3) also get baselines
BASELINE_CAMPAIGNS ?= $(filter t3 t3r,$(CAMPAIGNS))
all: $(foreach c,$(CAMPAIGNS),$(OUT)/$(c)/milps/cycles.parquet $(OUT)/$(c)/eval/summary.csv) \
     $(foreach c,$(BASELINE_CAMPAIGNS),$(OUT)/$(c)/baselines/baselines.parquet)

$(OUT)/%/campaign.toml: $(CONFIGS)/%.toml configs/testfield.toml $(BIN)/simulate
	$(BIN)/simulate --config $< --out $(OUT)/$* --force --quiet

$(OUT)/%/synced/clock_models.csv: $(OUT)/%/campaign.toml $(BIN)/sync
	$(BIN)/sync $(OUT)/$* --quiet > /dev/null

$(OUT)/%/milps/cycles.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/milps-extract
	@mkdir -p $(dir $@)
	$(BIN)/milps-extract --imu $(OUT)/$*/synced/imu_mobile.parquet --ref $(OUT)/$*/synced/imu_ref.parquet \
	    --campaign $(OUT)/$*/campaign.toml --out $@ 2> $(OUT)/$*/milps/extract.log || { cat $(OUT)/$*/milps/extract.log >&2; exit 1; }

FUSE_CONFIG ?=
FUSE_FLAGS = $(if $(FUSE_CONFIG),--config $(FUSE_CONFIG)) --quiet
# route 3 is the seed's heading experiment (7.4.3): its fuse runs corrupt the extracted z-rate
ROUTE3_CONFIG ?= configs/fuse-route3.toml
$(foreach c,$(BASELINE_CAMPAIGNS),$(eval $(OUT)/$(c)/fuse/%: FUSE_CONFIG = $(ROUTE3_CONFIG)))

$(OUT)/%/fuse/dr.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method dr $(FUSE_FLAGS)

$(OUT)/%/fuse/dr+baro.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method dr --baro $(FUSE_FLAGS)

$(OUT)/%/fuse/strapdown.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/fuse
	$(BIN)/fuse $(OUT)/$* --method strapdown --quiet

# the Kalman methods (each with --smooth also writes <run>+smooth.parquet)
$(OUT)/%/fuse/uwb.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method uwb --smooth $(FUSE_FLAGS)

$(OUT)/%/fuse/uwb+baro.parquet: $(OUT)/%/synced/clock_models.csv $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method uwb --baro --smooth $(FUSE_FLAGS)

$(OUT)/%/fuse/milps.parquet: $(OUT)/%/milps/cycles.parquet $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method milps --smooth $(FUSE_FLAGS)

$(OUT)/%/fuse/milps+baro.parquet: $(OUT)/%/milps/cycles.parquet $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method milps --baro --smooth $(FUSE_FLAGS)

$(OUT)/%/fuse/milps-akf-ll.parquet: $(OUT)/%/milps/cycles.parquet $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method milps --filter akf-ll $(FUSE_FLAGS)

$(OUT)/%/fuse/milps-free.parquet: $(OUT)/%/milps/cycles.parquet $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method milps --milps-free $(FUSE_FLAGS)

$(OUT)/%/fuse/uwb+baseline.parquet: $(OUT)/%/baselines/baselines.parquet $(BIN)/fuse $(FUSE_CONFIG)
	$(BIN)/fuse $(OUT)/$* --method uwb+baseline --smooth $(FUSE_FLAGS)

KALMAN = uwb uwb+baro milps milps+baro milps-akf-ll milps-free
tracks = $(foreach r,dr dr+baro strapdown $(KALMAN) $(if $(filter $(1),$(BASELINE_CAMPAIGNS)),uwb+baseline),$(OUT)/$(1)/fuse/$(r).parquet)

# evaluate reads every fuse/*.parquet of the campaign
.SECONDEXPANSION:
$(OUT)/%/eval/summary.csv: $$(call tracks,$$*) $(BIN)/evaluate
	$(BIN)/evaluate $(OUT)/$* --quiet

$(OUT)/%/baselines/baselines.parquet: $(OUT)/%/fuse/dr.parquet $(BIN)/baseline-lsq
	@mkdir -p $(dir $@)
	$(BIN)/baseline-lsq $(OUT)/$* --track $< 2> $(OUT)/$*/baselines/lsq.log || { cat $(OUT)/$*/baselines/lsq.log >&2; exit 1; }
