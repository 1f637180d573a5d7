# Smooth every mesh under $(SCANS) into $(OUT) (the same tree) and gate each output on its volume change.
#   make -f examples/Makefile SCANS=scans OUT=smoothed -j4
# A second `make` rebuilds only what changed. An output that breaks the gate (metrics exits 3) is deleted
# (.DELETE_ON_ERROR), so the next `make` retries it instead of saying "Nothing to be done".
SMOOTHCLI ?= smoothcli
SCANS     ?= scans
OUT       ?= smoothed
MAX_VOLUME_CHANGE ?= 1

.DELETE_ON_ERROR:
.PHONY: all

sources := $(shell find $(SCANS) -type f \( -name '*.ply' -o -name '*.obj' -o -name '*.off' -o -name '*.stl' \))
outputs := $(patsubst $(SCANS)/%,$(OUT)/%,$(sources))

all: $(outputs)

$(OUT)/%: $(SCANS)/%
	@mkdir -p $(@D)
	$(SMOOTHCLI) taubin $< $@ -q
	$(SMOOTHCLI) metrics $< $@ -q --max-volume-change $(MAX_VOLUME_CHANGE)
