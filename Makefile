# Two commands do everything on a fresh machine with Python 3.10+:
#   make demo    creates .venv, installs smoothcli, runs the demo on a bundled sample
#   make test    creates .venv, installs smoothcli with its test extra, runs the test suite
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin

.PHONY: demo test bench lint samples pictures man clean

# editable_mode=compat: the editable install is a plain path in a .pth, not an import hook (the hook took
# 40 ms of start-up before the first line of smoothcli ran: a window where Ctrl-C gave a traceback)
$(BIN)/smoothcli: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,fast,plot,render,dask]' --config-settings editable_mode=compat
	$(BIN)/python -m compileall -q smoothcli  # start-up reads bytecode even where writing it is disabled
	@touch $@

demo: $(BIN)/smoothcli
	$(BIN)/smoothcli demo --output smoothcli-demo

test: $(BIN)/smoothcli
	$(BIN)/python -m pytest

lint: $(BIN)/smoothcli
	$(BIN)/ruff check smoothcli tests bench scripts

# Peers (Open3D, PyMeshLab, libigl) are installed into the same venv; Open3D needs libusb-1.0.
bench: $(BIN)/smoothcli
	-$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python bench/run.py

# man pages (roff) generated from the click commands: man/smoothcli.1, man/smoothcli-COMMAND.1 (man -l man/smoothcli.1)
man: $(BIN)/smoothcli
	$(BIN)/python scripts/man.py man

samples: $(BIN)/smoothcli
	$(BIN)/python scripts/make_samples.py

# The README's pictures (committed under docs/pictures/, small palette PNGs): the demo sphere, and a
# CAD part from ../shared/meshes (skipped where that folder is absent) smoothed by each command in
# CAD_FILTERS, each run as `smoothcli NAME NOISY OUT -q $(NAME_ARGS)` (e.g. taubin_ARGS="-n 20").
# Choose the filters by naming them:  make pictures CAD_FILTERS="taubin hc denoise"
PICTURES    = docs/pictures
PICTURE_TMP = build/pictures
CAD_CLEAN   = ../shared/meshes/fandisk_gd_clean.obj
CAD_NOISY   = ../shared/meshes/fandisk_gd_noisy0.3.obj
CAD_FILTERS = taubin denoise
RENDER      = $(BIN)/smoothcli render --palette --size 320x240
cad_outputs = $(foreach f,$(CAD_FILTERS),$(PICTURE_TMP)/fandisk_$(f).obj)
cad_labels  = --label noisy $(foreach f,$(CAD_FILTERS),--label $(f))
demo_dir    = $(PICTURE_TMP)/demo

pictures: $(BIN)/smoothcli
	@mkdir -p $(PICTURES) $(PICTURE_TMP)
	$(BIN)/smoothcli demo --output $(demo_dir) --json > /dev/null
	$(RENDER) $(foreach s,noisy laplacian taubin cotangent hc sinc,$(demo_dir)/sphere_$(s).ply) \
	  --reference $(demo_dir)/sphere_clean.ply --label noisy --label Laplacian --label Taubin --label cotangent \
	  --label HC --label 'windowed sinc' \
	  -o $(PICTURES)/sphere_distance.png
ifneq ($(wildcard $(CAD_NOISY)),)
	$(MAKE) --no-print-directory $(cad_outputs)
	$(RENDER) $(CAD_CLEAN) $(CAD_NOISY) $(cad_outputs) --label clean $(cad_labels) \
	  -o $(PICTURES)/fandisk_shaded.png
	$(RENDER) $(CAD_NOISY) $(cad_outputs) $(cad_labels) --reference $(CAD_CLEAN) --color-by normal-error \
	  --color-max 60 -o $(PICTURES)/fandisk_normal_error.png
else
	@echo "$(CAD_NOISY) is absent: the CAD pictures are left as they are"
endif

$(PICTURE_TMP)/fandisk_%.obj: $(CAD_NOISY) | $(BIN)/smoothcli
	@mkdir -p $(@D)
	$(BIN)/smoothcli $* $< $@ -q $($*_ARGS)

clean:
	rm -rf $(VENV) smoothcli-demo .pytest_cache build/pictures
