# The campaign pipeline as make rules with real file dependencies: each product is rebuilt only when
# what it is made from changed, and several campaigns run in parallel (make -j2).
#   make -f pipelines/campaign.mk OUT=out/sim CAMPAIGNS="t1 t2" -j2
# Products per campaign (CONTRACT.md): campaign.toml, raw/, truth/ (simulate), synced/ (sync),
# milps/cycles.parquet and milps/kappa.csv (milps-extract), fuse/<run>.parquet (fuse; each run's
# fuse/<run>.done says "ran" or why it was skipped), baselines/baselines.parquet (baseline-lsq,
# four-tag campaigns), eval/summary.csv (evaluate).
# A recorded campaign: put its folder (campaign.toml, raw/) under OUT and name it in CAMPAIGNS; with
# no configs/campaigns/<name>.toml nothing is simulated, and the runs whose streams are missing
# are skipped.
OUT ?= out/sim
BIN ?= target/release
CAMPAIGNS ?= t1 t2 t1r t2r t3 t3r
CONFIGS ?= configs/campaigns

.PHONY: all
# every product is kept (make would delete the intermediate ones of pattern chains)
.SECONDARY:
# campaigns with the four-tag rectangle (route 3) also get baselines and the route-3 fuse settings:
# chosen by the campaign's own tags (four `lever_m` entries in its campaign.toml, or in the
# simulator config that will write it), never by its name
campaign_file = $(firstword $(wildcard $(OUT)/$(1)/campaign.toml $(CONFIGS)/$(1).toml))
four_tags = $(if $(call campaign_file,$(1)),$(shell [ "$$(grep -oE '(^|[^_a-z])lever_m *=' $(call campaign_file,$(1)) | wc -l)" -ge 4 ] && echo $(1)))
BASELINE_CAMPAIGNS ?= $(foreach c,$(CAMPAIGNS),$(call four_tags,$(c)))
# STATIC=<name>: also the Allan curves of that simulated campaign's rest (make demo: static)
STATIC ?=
all: $(foreach c,$(CAMPAIGNS),$(OUT)/$(c)/eval/summary.csv) $(if $(STATIC),$(OUT)/allan/$(STATIC)-adev.csv)

$(OUT)/%/campaign.toml: $(CONFIGS)/%.toml configs/testfield.toml $(BIN)/simulate
	$(BIN)/simulate --config $< --out $(OUT)/$* --force --quiet

$(OUT)/%/synced/clock_models.csv: $(OUT)/%/campaign.toml $(BIN)/sync
	$(BIN)/sync $(OUT)/$* --quiet > /dev/null

# MILPS: the reference IMU is optional (it checks the schedule and gives kappa)
$(OUT)/%/milps/extract.done: $(OUT)/%/synced/clock_models.csv $(BIN)/milps-extract
	@mkdir -p $(OUT)/$*/milps
	pipelines/need.sh $@ $(OUT)/$*/synced/imu_mobile.parquet -- sh -c '$(BIN)/milps-extract --imu $(OUT)/$*/synced/imu_mobile.parquet \
	    $$( [ -f $(OUT)/$*/synced/imu_ref.parquet ] && echo --ref $(OUT)/$*/synced/imu_ref.parquet ) \
	    --campaign $(OUT)/$*/campaign.toml --out $(OUT)/$*/milps/cycles.parquet 2> $(OUT)/$*/milps/extract.log || { cat $(OUT)/$*/milps/extract.log >&2; exit 1; }; printf "tool = \"pipeline\"\n" > $(OUT)/$*/milps/.extract.log.nlos'

FUSE_CONFIG ?=
FUSE_FLAGS = $(if $(FUSE_CONFIG),--config $(FUSE_CONFIG)) --quiet
# route 3 is the seed's heading experiment (7.4.3): its fuse runs corrupt the extracted z-rate
ROUTE3_CONFIG ?= configs/fuse-route3.toml
$(foreach c,$(BASELINE_CAMPAIGNS),$(eval $(OUT)/$(c)/fuse/%: FUSE_CONFIG = $(ROUTE3_CONFIG)))

# each run: RUN NAME | fuse flags | what it needs besides the synced mobile IMU
# (a run whose inputs are missing leaves fuse/<run>.done saying so; the report lists it)
S = $(OUT)/$*/synced
define RUN
$$(OUT)/%/fuse/$(1).done: $$(OUT)/%/synced/clock_models.csv $(3) $$(BIN)/fuse $$(FUSE_CONFIG) $$(ROUTE3_CONFIG)
	pipelines/need.sh $$@ $$(S)/imu_mobile.parquet $(4) -- $$(BIN)/fuse $$(OUT)/$$* $(2) $$(FUSE_FLAGS)
endef
$(eval $(call RUN,dr,--method dr,,))
$(eval $(call RUN,dr+baro,--method dr --baro,,$$(S)/imu_ref.parquet))
$(eval $(call RUN,strapdown,--method strapdown,,))
$(eval $(call RUN,uwb,--method uwb --smooth,,$$(S)/uwb.csv))
$(eval $(call RUN,uwb+baro,--method uwb --baro --smooth,,$$(S)/uwb.csv $$(S)/imu_ref.parquet))
$(eval $(call RUN,milps,--method milps --smooth,$$(OUT)/%/milps/extract.done,$$(OUT)/$$*/milps/cycles.parquet))
$(eval $(call RUN,milps+baro,--method milps --baro --smooth,$$(OUT)/%/milps/extract.done,$$(OUT)/$$*/milps/cycles.parquet $$(S)/imu_ref.parquet))
$(eval $(call RUN,milps-akf-ll,--method milps --filter akf-ll,$$(OUT)/%/milps/extract.done,$$(OUT)/$$*/milps/cycles.parquet))
$(eval $(call RUN,milps-akf-xx,--method milps --filter akf-xx,$$(OUT)/%/milps/extract.done,$$(OUT)/$$*/milps/cycles.parquet))
$(eval $(call RUN,milps-free,--method milps --milps-free,$$(OUT)/%/milps/extract.done,$$(OUT)/$$*/milps/cycles.parquet))
$(eval $(call RUN,uwb+baseline,--method uwb+baseline --smooth,$$(OUT)/%/baselines/lsq.done,$$(S)/uwb.csv $$(OUT)/$$*/baselines/baselines.parquet))

$(OUT)/%/baselines/lsq.done: $(OUT)/%/fuse/dr.done $(BIN)/baseline-lsq
	@mkdir -p $(OUT)/$*/baselines
	pipelines/need.sh $@ $(S)/uwb.csv $(OUT)/$*/fuse/dr.parquet -- sh -c '$(BIN)/baseline-lsq $(OUT)/$* --track $(OUT)/$*/fuse/dr.parquet 2> $(OUT)/$*/baselines/lsq.log || { cat $(OUT)/$*/baselines/lsq.log >&2; exit 1; }; printf "tool = \"pipeline\"\n" > $(OUT)/$*/baselines/.lsq.log.nlos'

KALMAN = uwb uwb+baro milps milps+baro milps-akf-ll milps-akf-xx milps-free
runs = dr dr+baro strapdown $(KALMAN) $(if $(filter $(1),$(BASELINE_CAMPAIGNS)),uwb+baseline)
stamps = $(foreach r,$(call runs,$(1)),$(OUT)/$(1)/fuse/$(r).done)

# evaluate reads every fuse/*.parquet of the campaign (a recorded campaign without truth/ too)
.SECONDEXPANSION:
$(OUT)/%/eval/summary.csv: $$(call stamps,$$*) $(BIN)/evaluate
	$(BIN)/evaluate $(OUT)/$* --quiet

# Allan deviation of the mobile IMU at rest (the first 1800 s of configs/campaigns/static.toml, on
# the IMU's own clock: 10 s to 1790 s lie inside the rest)
$(OUT)/allan/%-adev.csv: $(OUT)/%/campaign.toml $(BIN)/allan
	@mkdir -p $(dir $@)
	$(BIN)/allan $(OUT)/$*/raw/imu_mobile.parquet --columns gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z \
	    --window 10,1790 --kind oadev --taus log:8 --out $@ --coeffs $(OUT)/allan/$*-coeffs.csv \
	    --plot $(OUT)/allan/$*-adev.png --plot $(OUT)/allan/$*-adev.svg --quiet > /dev/null
