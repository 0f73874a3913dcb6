# idol-lightning: every command a user needs. The first target run creates .venv.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PRESET ?= mini
SEED ?= 0
DATA ?= data/sim-$(PRESET)-seed$(SEED)
ARGS ?=
# The command-line tools of this checkout's package (python -m from here, not whatever the venv's scripts point at).
EVAL = OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) $(PY) -m idol_lightning.cli.evaluate
TABLES_CLI = OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) $(PY) -m idol_lightning.cli.tables
DATA_CLI := $(PY) -m idol_lightning.cli.data
# Torch threads for training and evaluation: one is fastest for these small LSTMs on a shared 2-core machine.
THREADS ?= 1
# glibc malloc without mmap for large blocks, freed memory kept: a training step's activations (hundreds of MB for
# the position net's 2000-sample windows) are otherwise mapped and page-faulted afresh every step (make bench:
# docs/benchmarks.md, "Training throughput").
MALLOC_ENV := MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=17179869184

.PHONY: install train test test-all data validate realism sweep bench table1-runs table1 table1-cross-device ablation-magnetometer ablation-tbptt ablation-ensemble broad broad-finetune broad-augmented nexus5 nexus5-position tyrex-root position position-inputs table2 table3 table4 ablation-curriculum reproduce reproduce-tables report clean help

help:  ## list the targets
	@grep -E '^[a-z0-9_-]+:.*##' $(MAKEFILE_LIST) | sed 's/:.*##/\t/'

$(VENV)/.installed: pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -c constraints.txt torch   # the CPU wheel on disk; never a CUDA build
	$(VENV)/bin/pip install --quiet -c constraints.txt -e '.[test,sweep]'
	touch $@

install: $(VENV)/.installed  ## create .venv and install the project (torch CPU first)

train: install  ## main job: simulate PRESET if absent, train OrientNet, test it, print the numbers
	OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) WANDB_MODE=offline $(PY) train.py data.simulate.preset=$(PRESET) data.simulate.seed=$(SEED) $(ARGS)

# Test processes (pytest-xdist); each test file runs in one of them, so a module's fixtures are built once.
TEST_JOBS ?= 2
test: install  ## the default test suite (under 10 minutes on 2 cores; TEST_JOBS=0 runs it in one process)
	WANDB_MODE=disabled $(PY) -m pytest -q -n $(TEST_JOBS) --dist loadfile --durations=15

test-all: install  ## every test, the slow ones included
	WANDB_MODE=disabled $(PY) -m pytest -q -m ""

data: install  ## simulate PRESET into DATA
	$(DATA_CLI) simulate --preset $(PRESET) --seed $(SEED) --out $(DATA)

validate: install  ## validate the dataset root DATA
	$(DATA_CLI) validate $(DATA)

realism: install  ## regenerate the simulator realism figures of the README (docs/figures)
	@test -d $(DATA) || $(DATA_CLI) simulate --preset $(PRESET) --seed $(SEED) --out $(DATA)
	$(DATA_CLI) realism --root $(DATA) --out docs/figures --field-models

sweep: install  ## a named multirun sweep from sweeps/, e.g. make sweep SWEEP=orientnet_lr
	OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) WANDB_MODE=offline $(PY) train.py -m --config-dir sweeps +sweep=$(SWEEP) $(ARGS)

TRAIN = OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) WANDB_MODE=offline $(PY) train.py
BUILDINGS ?= b1 b2 b3
FORCE ?=
# LAUNCHER=cell_local | cell_slurm (conf/hydra/launcher/): every training cell runs as one submitit job (on this
# machine, or one SLURM job per cell), LAUNCHER_ARGS its hydra.launcher.* overrides (docs/experiments.md).
LAUNCHER ?=
LAUNCHER_ARGS ?=
# resume=true: an interrupted cell continues from its folder's last.ckpt (FORCE=1 starts it afresh).
RESUME = $(if $(FORCE),,resume=true)
# $(call train_cell_at,FOLDER,OVERRIDES): one training run into FOLDER, skipped when FOLDER/status.json says
# it completed (FORCE=1 trains again); a failed run (or a launcher job that did not complete) stops make.
define train_cell_at
if [ -z "$(FORCE)" ] && grep -qs '"completed"' $(1)/status.json; then echo "$(1): trained already (FORCE=1 trains again)"; \
elif [ -z "$(LAUNCHER)" ]; then $(TRAIN) $(2) hydra.run.dir=$(1) $(RESUME) $(ARGS) || exit $$?; \
else $(TRAIN) -m hydra/launcher=$(LAUNCHER) $(LAUNCHER_ARGS) $(2) hydra.sweep.dir=$(1) hydra.sweep.subdir=. $(RESUME) $(ARGS) \
  && grep -qs '"completed"' $(1)/status.json || { echo "$(1): the $(LAUNCHER) job did not complete ($(1)/status.json, $(1)/.submitit)" >&2; exit 1; }; fi
endef
# $(call train_cell,FOLDER,OVERRIDES): train_cell_at on the simulator's PRESET and SEED.
train_cell = $(call train_cell_at,$(1),$(2) data.simulate.preset=$(PRESET) data.simulate.seed=$(SEED))


T1 := outputs/table1/$(PRESET)
POS := outputs/position/$(PRESET)
# Table 1's training length at paper scale: the paper's 20 epochs (the experiments' 60 are for mini, a sixth of the data).
T1_ARGS_paper := trainer.max_epochs=20

# Training cells: one phony target per run folder, `cell/<folder>`, trained where its status.json does not say
# completed. Every target below names the cells it reads as prerequisites, so `make -jN` trains independent cells
# side by side and no cell is trained twice. $(call cell_rule,FOLDER,OVERRIDES) defines cell/FOLDER.
define cell_rule
.PHONY: cell/$(1)
cell/$(1): install
	@$$(call train_cell,$(1),$(2))
endef
# Table 1 and the OrientNet ablations (building 1).
$(foreach b,b1 b2 b3,$(eval $(call cell_rule,$(T1)/orientnet/$(b),+experiment=table1_orientnet building=$(b) $(T1_ARGS_$(PRESET)))))
$(foreach b,b1 b2 b3,$(eval $(call cell_rule,$(T1)/brossard/$(b),+experiment=table1_brossard building=$(b) $(T1_ARGS_$(PRESET)))))
$(eval $(call cell_rule,$(T1)/orientnet_magnetometer_off/b1,+experiment=ablation_magnetometer_off building=b1 $(T1_ARGS_$(PRESET))))
$(eval $(call cell_rule,$(T1)/orientnet_tbptt/b1,+experiment=table1_orientnet_tbptt building=b1 $(T1_ARGS_$(PRESET))))
$(foreach b,b1 b2 b3,$(eval $(call cell_rule,$(T1)/orientnet_seed1/$(b),+experiment=table1_orientnet building=$(b) seed=1 $(T1_ARGS_$(PRESET)))))
# Position models: the folder of their runs (outputs/position/PRESET/MODEL/<building>) and their experiment.
MODEL ?= idol
POSITION_MODELS := idol ionet ronin_lstm ronin_tcn ronin_resnet tlio
EXPERIMENT_idol := idol_position
EXPERIMENT_ionet := ionet
EXPERIMENT_ronin_lstm := ronin_lstm
EXPERIMENT_ronin_tcn := ronin_tcn
EXPERIMENT_ronin_resnet := ronin_resnet
EXPERIMENT_tlio := tlio_position
EXPERIMENT_idol_fixed_length := idol_position_fixed_length
# The position runs' budget on mini, sized so that make reproduce PRESET=mini fits in 90 min on 2 cores (other presets
# train the experiments as written). IDOL keeps the experiment's windows (every 200 samples) and runs its curriculum
# 100 -> 2000 over 6 epochs, then 2 at 2000 (the experiment: over 15, then 5); the fixed-length ablation gets the same
# sample budget, 5 epochs of 2000-sample windows (the experiment: 13). The baselines keep their epochs and schedules
# with windows every 30 samples instead of 10 (3x fewer).
POS_ARGS_mini_idol := trainer.max_epochs=8 callbacks.curriculum.duration=6
POS_ARGS_mini_idol_fixed_length := trainer.max_epochs=5
$(foreach m,ionet ronin_lstm ronin_tcn ronin_resnet tlio,$(eval POS_ARGS_mini_$(m) := data.stride=30))
$(foreach m,$(POSITION_MODELS) idol_fixed_length,$(foreach b,b1 b2 b3,$(eval $(call cell_rule,$(POS)/$(m)/$(b),+experiment=$(EXPERIMENT_$(m)) building=$(b) subjects=all $(POS_ARGS_$(PRESET)_$(m))))))
# IDOL fine-tuned end to end (+experiment=idol_joint: OrientNet + the EKF + the position net on the 5-D pose), one cell
# per building, the `idol_joint` row of Tables 2-3. It starts from the building's IDOL position run at its final epoch
# (checkpoints/last.ckpt, the one the tables read) and Table 1's OrientNet run at its best checkpoint (the one the
# tables' learned orientation takes; its file name is known only once that run has trained, so the override names the
# folder and ${idol.best_checkpoint:FOLDER} finds the file when the cell starts), with the tables' gated bias-state EKF
# inside at the settings Table 1 chose for it on validation trajectories (task.ekf_record: <T1>/building<k>/tuning.json,
# written by Table 1's evaluation). So each cell depends on those two cells and on Table 1 through reproduced/table1,
# not table1: reproduced/table1 makes Table 1 only where its table1.csv is absent (as make reproduce does, once), where
# the phony table1 would re-run its evaluation (7.6 min on mini) each time a joint cell or Table 2 is made. A Table 1
# made for fewer BUILDINGS has no record for the others: the cell then stops, naming the missing tuning.json
# (make table1 remakes it).
# On mini, 1 epoch of windows every 2000 samples (the experiment: 5 epochs every 100, 100x the steps): each step runs
# the EKF sample by sample for its gradients (about 5 min per epoch of building 1 at every 400 samples, docs/results.md),
# so the experiment's budget would take hours per building against make reproduce's 90 min for everything.
# ($$$$ in JOINT_ARGS: make expands a cell's overrides twice, and the shell's single quotes keep the $ for Hydra.)
POS_ARGS_mini_idol_joint := data.stride=2000 trainer.max_epochs=1
EXPERIMENT_idol_joint := idol_joint  # make position MODEL=idol_joint
JOINT_ARGS = +experiment=idol_joint building=$(1) subjects=all task.position_checkpoint=$(POS)/idol/$(1)/checkpoints/last.ckpt \
	'task.orientation_checkpoint=$$$${idol.best_checkpoint:$(T1)/orientnet/$(1)}' task.ekf=bias_gated \
	task.ekf_record=$(T1)/building$(subst b,,$(1))/tuning.json $(POS_ARGS_$(PRESET)_idol_joint)
$(foreach b,b1 b2 b3,$(eval $(call cell_rule,$(POS)/idol_joint/$(b),$(call JOINT_ARGS,$(b)))))
$(foreach b,b1 b2 b3,$(eval cell/$(POS)/idol_joint/$(b): cell/$(POS)/idol/$(b) cell/$(T1)/orientnet/$(b) reproduced/table1))

T1_CELLS = $(foreach b,$(BUILDINGS),cell/$(T1)/orientnet/$(b) cell/$(T1)/brossard/$(b))
ORIENTNET_CELLS := $(foreach b,b1 b2 b3,cell/$(T1)/orientnet/$(b))
# The position runs each table reads (IONet only in building 1: Table 2 is its only table, as in the paper; the joint
# fine-tuning's cells bring Table 1 with them, above).
TABLE2_CELLS := cell/$(T1)/orientnet/b1 $(foreach m,$(POSITION_MODELS) idol_joint,cell/$(POS)/$(m)/b1)
TABLE3_CELLS := $(ORIENTNET_CELLS) $(foreach m,idol ronin_lstm ronin_tcn ronin_resnet tlio idol_joint,$(foreach b,b1 b2 b3,cell/$(POS)/$(m)/$(b)))
TABLE4_CELLS := cell/$(T1)/orientnet/b1 $(foreach m,ronin_lstm ronin_tcn ronin_resnet tlio,cell/$(POS)/$(m)/b1)
CURRICULUM_CELLS := cell/$(POS)/idol/b1 cell/$(POS)/idol_fixed_length/b1
MAGNETOMETER_CELLS := cell/$(T1)/orientnet/b1 cell/$(T1)/orientnet_magnetometer_off/b1
TBPTT_CELLS := cell/$(T1)/orientnet/b1 cell/$(T1)/orientnet_tbptt/b1
ENSEMBLE_CELLS := $(ORIENTNET_CELLS) $(foreach b,b1 b2 b3,cell/$(T1)/orientnet_seed1/$(b))

table1-runs: $(T1_CELLS)  # OrientNet and Brossard per building (BUILDINGS), each trained where it has not completed

table1: table1-runs  ## Table 1: OrientNet and Brossard per building (trained where absent), every orientation method, markdown + CSV in outputs/table1/PRESET
	$(EVAL) table1 --orientnet-runs $(T1)/orientnet --brossard-runs $(T1)/brossard --out $(T1) --cross-building

CROSS := outputs/table1/$(PRESET)-phones_unseen
$(eval $(call cell_rule,$(CROSS)/orientnet/b1,+experiment=table1_orientnet_cross_device building=b1 $(T1_ARGS_$(PRESET))))
table1-cross-device: cell/$(CROSS)/orientnet/b1  ## Table 1's cross-device column: OrientNet trained on building 1's known subjects' phones, tested on unknown subjects with phone models never seen in training, every recording calibrated from its own readings
	$(EVAL) table1 --orientnet-runs $(CROSS)/orientnet --out $(CROSS)

ablation-magnetometer: $(MAGNETOMETER_CELLS)  ## OrientNet with and without the magnetometer input in building 1 (Table 1's run and +experiment=ablation_magnetometer_off), alone and with the EKF
	$(TABLES_CLI) --spec conf/tables/ablation_magnetometer.yaml --orientnet-runs $(T1)/orientnet --out $(T1)/ablation_magnetometer

ablation-tbptt: $(TBPTT_CELLS)  ## OrientNet trained with its LSTM state carried across windows (truncated BPTT) against Table 1's independent windows, building 1; then each run's memory diagnostic
	$(TABLES_CLI) --spec conf/tables/ablation_tbptt.yaml --orientnet-runs $(T1)/orientnet --out $(T1)/ablation_tbptt
	$(EVAL) table1 --orientnet-runs $(T1)/orientnet_tbptt --methods orientnet --out $(T1)/ablation_tbptt/diagnostics_tbptt --no-wandb

ablation-ensemble: $(ENSEMBLE_CELLS)  ## a deep ensemble of two OrientNets (Table 1's and the same trained with seed=1) against one, alone and through Table 1's EKF choice, every building
	$(TABLES_CLI) --spec conf/tables/ablation_ensemble.yaml --orientnet-runs $(T1)/orientnet --out $(T1)/ablation_ensemble

broad: install  ## the Table-1 comparison on real BROAD recordings (outputs/broad; trials in $$BROAD_ROOT or data/broad, docs/data.md)
	OMP_NUM_THREADS=$(THREADS) IDOL_TORCH_THREADS=$(THREADS) $(MALLOC_ENV) WANDB_MODE=offline $(PY) train.py +experiment=orientnet_broad hydra.run.dir=outputs/broad/orientnet $(ARGS)
	$(EVAL) table1 --orientnet-runs outputs/broad/orientnet --out outputs/broad

# The simulator-pretrained OrientNet that broad-finetune starts from: the best epoch of Table 1's paper-scale building-1 run.
PRETRAINED ?= $(lastword $(sort $(wildcard outputs/table1/paper/orientnet/b1/checkpoints/epoch_*.ckpt)))
broad-finetune: install  ## BROAD: OrientNet from scratch (make broad's run) against pretrained on the paper-scale simulator and fine-tuned on the same trials (PRETRAINED=checkpoint)
	@test -n "$(PRETRAINED)" || { echo "make broad-finetune: no pretrained OrientNet; run make table1-runs PRESET=paper BUILDINGS=b1 or pass PRETRAINED=<checkpoint>" >&2; exit 2; }
	@$(call train_cell_at,outputs/broad/orientnet,+experiment=orientnet_broad)
	@$(call train_cell_at,outputs/broad/orientnet_finetune,+experiment=orientnet_broad_finetune task.init_from=$(PRETRAINED))
	$(TABLES_CLI) --spec conf/tables/broad_finetune.yaml --orientnet-runs outputs/broad/orientnet --out outputs/broad/finetune

broad-augmented: install  ## BROAD: OrientNet from scratch (make broad's run) against the same trained with yaw + time-warp augmentation of its training windows (+experiment=orientnet_broad_augmented), alone and with the EKF
	@$(call train_cell_at,outputs/broad/orientnet,+experiment=orientnet_broad)
	@$(call train_cell_at,outputs/broad/orientnet_augmented,+experiment=orientnet_broad_augmented)
	$(TABLES_CLI) --spec conf/tables/broad_augmented.yaml --orientnet-runs outputs/broad/orientnet --out outputs/broad/augmented

# The Tyrex LG Nexus 5 recordings (docs/real_phones.md): TYREX_ROOT, default ../shared/data/tyrex_nexus5 beside the
# checkout (where CI machines carry it, like BROAD_ROOT).
TYREX_ROOT ?= ../shared/data/tyrex_nexus5
NEXUS5 := outputs/nexus5
# OrientNet from scratch on train/ (docs/real_phones.md, regime 1): Table 1's experiment on the real recordings, each
# calibrated from its own readings (the trials have no calibration segments), the phone's frame as the device frame,
# the site field estimated from train/'s NoDist files, 100 epochs (52 min on the shared 2-core machine).
NEXUS5_TRAIN := +experiment=table1_orientnet data=idol data.root=$(abspath $(TYREX_ROOT)) data.reader.extrinsic=identity \
	data.calibration=recording data.recording_calibration.site_field_uT=42.1 \
	data.recording_calibration.site_inclination_deg=58.4 trainer.max_epochs=100
# $(call cell_rule_at,FOLDER,OVERRIDES): cell/FOLDER as cell_rule defines it, on data of its own (no simulator preset).
define cell_rule_at
.PHONY: cell/$(1)
cell/$(1): install
	@$$(call train_cell_at,$(1),$(2))
endef
$(eval $(call cell_rule_at,$(NEXUS5)/orientnet_scratch,$(NEXUS5_TRAIN)))
cell/$(NEXUS5)/orientnet_scratch: tyrex-root

tyrex-root:  # the recordings are there, or make stops before training
	@test -d "$(TYREX_ROOT)/building1/train" || { echo "make nexus5: no Tyrex Nexus 5 recordings at $(TYREX_ROOT) (set TYREX_ROOT=DIR; docs/real_phones.md)" >&2; exit 2; }

nexus5: cell/$(NEXUS5)/orientnet_scratch  ## the real-phone table on the Tyrex LG Nexus 5 recordings ($$TYREX_ROOT): OrientNet trained from scratch on train/ (where it has not completed), then the phone's rotation vector, VQF, Madgwick, Mahony, MUSE, OrientNet and its EKF on known/ and unknown/, NoDist and Dist, in the project's RMSE and the data's README convention (outputs/nexus5/table)
	$(TABLES_CLI) --spec conf/tables/nexus5.yaml --orientnet-runs $(NEXUS5)/orientnet_scratch --out $(NEXUS5)/table

# Position on the same recordings (conf/tables/nexus5_position.yaml): RoNIN-ResNet, TLIO and IDOL's position net
# trained on train/ with the ground-truth orientation at the mini budget (train/ is about as long as mini's
# building 1), each tested with the rotation vector, the learned orientation (the run above) and the ground truth.
NEXUS5_POS := $(NEXUS5)/position
NEXUS5_DATA := data=idol data.root=$(abspath $(TYREX_ROOT)) data.reader.extrinsic=identity building=b1 subjects=all
$(eval $(call cell_rule_at,$(NEXUS5_POS)/tlio/b1,+experiment=tlio_position $(NEXUS5_DATA)))
$(eval $(call cell_rule_at,$(NEXUS5_POS)/ronin_resnet/b1,+experiment=ronin_resnet $(NEXUS5_DATA) $(POS_ARGS_mini_ronin_resnet)))
$(eval $(call cell_rule_at,$(NEXUS5_POS)/idol/b1,+experiment=idol_position $(NEXUS5_DATA) $(POS_ARGS_mini_idol)))
NEXUS5_POS_CELLS := $(foreach m,tlio ronin_resnet idol,cell/$(NEXUS5_POS)/$(m)/b1)
$(NEXUS5_POS_CELLS): tyrex-root

nexus5-position: cell/$(NEXUS5)/orientnet_scratch $(NEXUS5_POS_CELLS)  ## the real-phone position table on the Tyrex Nexus 5 recordings: PDR, RoNIN-ResNet, TLIO and IDOL with the rotation vector, learned and ground-truth orientation, known/ and unknown/, by carrying mode (outputs/nexus5/position/table)
	$(TABLES_CLI) --spec conf/tables/nexus5_position.yaml --position-runs $(NEXUS5_POS) --orientation-runs $(NEXUS5)/orientnet_scratch --out $(NEXUS5_POS)/table

ifneq ($(filter position,$(MAKECMDGOALS)),)
ifeq ($(EXPERIMENT_$(MODEL)),)
$(error make position: unknown MODEL=$(MODEL); choose from $(POSITION_MODELS) idol_fixed_length idol_joint)
endif
endif
position: $(foreach b,$(BUILDINGS),cell/$(POS)/$(MODEL)/$(b))  ## a position model per building (MODEL=idol|ionet|ronin_lstm|ronin_tcn|ronin_resnet|tlio; ground-truth orientation; MODEL=idol_joint: IDOL fine-tuned end to end after Table 1), runs in outputs/position/PRESET/MODEL/<building>, each trained where it has not completed

position-inputs: $(sort $(TABLE2_CELLS) $(TABLE3_CELLS) $(TABLE4_CELLS))  # the runs Tables 2–4 read: Table 1's OrientNet runs (the learned orientation), the position models and the joint fine-tuning (after Table 1), each trained where absent

TABLE = $(TABLES_CLI) --position-runs $(POS) --orientation-runs $(T1)/orientnet
table2: $(TABLE2_CELLS)  ## Table 2: position error in building 1, known vs unknown subjects (trains the OrientNet and position runs, and Table 1 and the joint fine-tuning, if absent)
	$(TABLE) --spec conf/tables/table2.yaml --out $(POS)/table2

table3: $(TABLE3_CELLS)  ## Table 3: position error per building, separately trained (trains the runs, and Table 1 and the joint fine-tuning, if absent)
	$(TABLE) --spec conf/tables/table3.yaml --out $(POS)/table3

table4: $(TABLE4_CELLS)  ## Table 4: R-LSTM, R-TCN, R-ResNet, TLIO in building 1 with API, learned and ground-truth orientation
	$(TABLE) --spec conf/tables/table4.yaml --out $(POS)/table4

ablation-curriculum: $(CURRICULUM_CELLS)  ## IDOL's position net in building 1 with and without the curriculum, same sample budget
	$(TABLE) --spec conf/tables/ablation_curriculum.yaml --out $(POS)/ablation_curriculum

REPORT_DIR := outputs/report/$(PRESET)
# make reproduce runs JOBS cells or tables at once (one torch thread each): 2 on this 2-core machine.
JOBS ?= 2
# The tables of make reproduce: the make target, the file it writes, and the cells it reads.
REPRODUCED := table1 table2 table3 table4 ablation-curriculum ablation-magnetometer ablation-tbptt
DONE_table1 = $(T1)/table1.csv
DONE_table2 = $(POS)/table2/table2.csv
DONE_table3 = $(POS)/table3/table3.csv
DONE_table4 = $(POS)/table4/table4.csv
DONE_ablation-curriculum = $(POS)/ablation_curriculum/ablation_curriculum.csv
DONE_ablation-magnetometer = $(T1)/ablation_magnetometer/ablation_magnetometer.csv
DONE_ablation-tbptt = $(T1)/ablation_tbptt/ablation_tbptt.csv
CELLS_table1 = $(T1_CELLS)
CELLS_table2 = $(TABLE2_CELLS)
CELLS_table3 = $(TABLE3_CELLS)
CELLS_table4 = $(TABLE4_CELLS)
CELLS_ablation-curriculum = $(CURRICULUM_CELLS)
CELLS_ablation-magnetometer = $(MAGNETOMETER_CELLS)
CELLS_ablation-tbptt = $(TBPTT_CELLS)
# The order make -j starts the reproduction's jobs in (measured on mini, minutes on one core): Table 1's cells
# first, so that its evaluation (7.6 min, the longest) runs beside the position trainings rather than alone at
# the end (make starts a table when its turn in this list comes and its cells are done, not earlier), then the
# rest of the cells longest first, then the other tables longest first. The joint fine-tuning's cells come right after
# Table 1, which they read (its EKF record): each starts as soon as Table 1 is made and a job is free.
REPRODUCE_ORDER := cell/$(T1)/orientnet/b1 cell/$(T1)/orientnet_magnetometer_off/b1 \
	cell/$(T1)/orientnet/b2 cell/$(T1)/orientnet/b3 $(foreach b,b1 b2 b3,cell/$(T1)/brossard/$(b)) \
	cell/$(POS)/idol_fixed_length/b1 $(foreach b,b1 b2 b3,cell/$(POS)/idol/$(b)) cell/$(POS)/ronin_resnet/b1 \
	cell/$(POS)/ionet/b1 cell/$(POS)/ronin_tcn/b1 reproduced/table1 $(foreach b,b1 b2 b3,cell/$(POS)/idol_joint/$(b)) \
	$(foreach m,ronin_resnet ronin_tcn ronin_lstm tlio,$(foreach b,b2 b3,cell/$(POS)/$(m)/$(b))) cell/$(POS)/ronin_lstm/b1 \
	cell/$(POS)/tlio/b1 cell/$(T1)/orientnet_tbptt/b1 \
	$(addprefix reproduced/,table3 table4 table2 ablation-tbptt ablation-magnetometer ablation-curriculum)
# reproduced/NAME: the table NAME made (after its cells) unless its file exists (FORCE=1 remakes it), its wall time
# appended to wall_times.jsonl. The table's own make runs with FORCE= so that FORCE=1 trains each cell once. make -n
# runs this recipe too (it calls $(MAKE), to print the table's plan): a dry run (DRY_RUN) records no wall time.
DRY_RUN = $(findstring n,$(firstword -$(MAKEFLAGS)))
define reproduced_rule
.PHONY: reproduced/$(1)
reproduced/$(1): $$(CELLS_$(1))
	@$$(if $$(DRY_RUN),,mkdir -p $$(REPORT_DIR);) if [ -z "$$(FORCE)" ] && [ -e $$(DONE_$(1)) ]; then echo "$(1): done ($$(DONE_$(1)); FORCE=1 remakes)"; \
	else start=$$$$(date +%s); $$(MAKE) --no-print-directory $(1) PRESET=$$(PRESET) SEED=$$(SEED) FORCE= || exit $$$$?; \
	echo "{\"target\": \"$(1)\", \"seconds\": $$$$(( $$$$(date +%s) - start ))}" >> $$(if $$(DRY_RUN),/dev/null,$$(REPORT_DIR)/wall_times.jsonl); fi
endef
$(foreach t,$(REPRODUCED),$(eval $(call reproduced_rule,$(t))))
reproduce-tables: $(REPRODUCE_ORDER) $(addprefix reproduced/,$(REPRODUCED))

reproduce: install  ## every table of the paper and the ablations on PRESET, JOBS cells at once (cells and tables that exist are kept; FORCE=1 redoes them), then make report
	@mkdir -p $(REPORT_DIR); start=$$(date +%s); status=0; \
	$(MAKE) --no-print-directory -k -j$(JOBS) reproduce-tables PRESET=$(PRESET) SEED=$(SEED) || status=$$?; \
	echo "{\"target\": \"reproduce (all, $(JOBS) jobs)\", \"seconds\": $$(( $$(date +%s) - start ))}" >> $(REPORT_DIR)/wall_times.jsonl; \
	$(MAKE) --no-print-directory report PRESET=$(PRESET) || status=$$?; exit $$status

# The report's name: REPORT_paper.md for paper, REPORT.md otherwise; mini's and paper's are copied into docs/.
REPORT_NAME := $(if $(filter paper,$(PRESET)),REPORT_paper,REPORT)
REPORT_FIGURES := $(shell echo $(REPORT_NAME) | tr A-Z a-z)_figures
# Every training cell of make reproduce, listed in the report with its status, epochs and training time.
REPRODUCE_CELLS = $(sort $(patsubst cell/%,%,$(filter cell/%,$(foreach t,$(REPRODUCED),$(CELLS_$(t))))))
report: install  ## REPORT.md of PRESET from the tables make reproduce wrote, with every cell's status and training time (outputs/report/PRESET; mini and paper also docs/REPORT.md, docs/REPORT_paper.md)
	@status=0; $(EVAL) report --preset $(PRESET) --out $(REPORT_DIR)/$(REPORT_NAME).md --wall-times $(REPORT_DIR)/wall_times.jsonl \
	  --cells $(REPRODUCE_CELLS) || status=$$?; \
	if [ $$status -le 1 ] && { [ "$(PRESET)" = mini ] || [ "$(PRESET)" = paper ]; }; then rm -rf docs/$(REPORT_FIGURES) \
	  && cp $(REPORT_DIR)/$(REPORT_NAME).md docs/ && { [ ! -d $(REPORT_DIR)/$(REPORT_FIGURES) ] || cp -r $(REPORT_DIR)/$(REPORT_FIGURES) docs/; } \
	  && echo "copied to docs/$(REPORT_NAME).md (an incomplete report too: it names what is missing)"; fi; exit $$status

bench: install  ## speed benchmarks against docs/benchmarks.md (simulates PRESET in a temp dir, prints a table; ARGS="--only training": the training throughput alone)
	$(MALLOC_ENV) $(PY) benchmarks/bench.py --preset $(PRESET) $(ARGS)

clean:  ## remove run outputs (keeps data and .venv)
	rm -rf outputs multirun
