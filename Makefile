# Quick start: `make demo` (install + main job on the built-in default), `make test` (install + tests).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
OUT ?= out/demo
STAMP := $(VENV)/.installed

.PHONY: demo test lint install clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# the CPU build of torch (a local wheel on these machines; never a CUDA build)
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[test]'
	# headless rendering: pyrender over EGL/OSMesa (it pins PyOpenGL 3.1.0, with which OSMesa
	# fails, hence the upgrade); without these libraries scanimate falls back to its own
	# numpy rasteriser
	ldconfig -p | grep -q libOSMesa || { apt-get update -qq && apt-get install -y -qq \
		libegl1 libgl1 libosmesa6; } || echo "warning: could not install EGL/OSMesa"
	{ $(PY) -m pip install --quiet pyrender && \
		$(PY) -m pip install --quiet -U 'pyopengl>=3.1.10'; } || echo "warning: no pyrender"
	# the browser tests and the demo's viewer screenshots: Debian's Chromium and chromedriver
	{ command -v chromium && command -v chromedriver; } >/dev/null || { apt-get update -qq && \
		apt-get install -y -qq chromium chromium-driver; } || \
		echo "warning: no chromium (the browser tests skip)"
	# Blender as a Python module (GPL) for the Blender GLB test, in an environment of its own:
	# bpy 5.0.1 pins numpy < 2, which must not replace this venv's numpy
	ls -d $(VENV)/bpy/lib/python*/site-packages/bpy >/dev/null 2>&1 || { \
		$(PYTHON) -m venv $(VENV)/bpy && \
		$(VENV)/bpy/bin/python -m pip install --quiet bpy==5.0.1; } || \
		{ rm -rf $(VENV)/bpy; echo "warning: no bpy (the Blender tests skip)"; }
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m scanimate demo --out $(OUT)

test: $(STAMP)
	$(PY) -m ruff check src tests scripts
	$(PY) -m pytest

lint: $(STAMP)
	$(PY) -m ruff check src tests scripts

clean:
	rm -rf $(VENV) out build *.egg-info
