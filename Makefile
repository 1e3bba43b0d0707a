# stelaevis — set-up, demo and tests on a Debian machine (run as root, or with sudo available).
#   make demo   installs everything (system packages, a virtualenv, the project) and reveals the
#               carvings of the bundled sample stela (mesh + PNG in out/)
#   make test   same set-up, then lint and the whole test suite (GUI tests under Xvfb)
#   make test-fast  lint and the tests not marked `slow` (day-to-day work; `make test` runs all)

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= out
SAMPLE ?= sample_data/stela_closed.vtp

APT_PACKAGES = libusb-1.0-0 xvfb xauth libgl1 libegl1 libgl1-mesa-dri libegl-mesa0 \
  libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 \
  libxcb-render-util0 libxcb-shape0 libxcb-xinerama0 libxcb-xkb1 libdbus-1-3 libfontconfig1 \
  libglib2.0-0

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup system venv demo test test-fast lint bench wheel clean

setup: system venv

system: $(VENV)/.system-stamp
$(VENV)/.system-stamp:
	@if command -v apt-get >/dev/null 2>&1; then \
	  missing=""; for p in $(APT_PACKAGES); do \
	    dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	  if ! $(PYTHON) -c 'import venv, ensurepip' >/dev/null 2>&1; then missing="$$missing python3-venv"; fi; \
	  if [ -n "$$missing" ]; then \
	    echo "installing system packages:$$missing"; \
	    $(SUDO) apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; \
	  fi; \
	else echo "apt-get not found: install the equivalents of: $(APT_PACKAGES)"; fi
	@mkdir -p $(VENV) && touch $@

venv: $(VENV)/.install-stamp
$(VENV)/.install-stamp: pyproject.toml $(VENV)/.system-stamp
	@[ -x $(BIN)/python ] || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip setuptools wheel
	$(BIN)/python -m pip install -q -e ".[gui,dev]"
	@touch $@

demo: setup
	@mkdir -p $(OUT)
	$(BIN)/stelaevis info $(SAMPLE)
	$(BIN)/stelaevis ao $(SAMPLE) -o $(OUT)/stela_vo.ply --method vo --radius 10 \
	  --png $(OUT)/stela_vo.png --overwrite
	@echo "demo done: open $(OUT)/stela_vo.ply in any viewer (grey = volumetric obscurance), or see $(OUT)/stela_vo.png"

lint: setup
	$(BIN)/ruff check stelaevis filters gui tests bench

test: setup lint
	$(BIN)/pytest

test-fast: setup lint
	$(BIN)/pytest -m "not slow"

bench: setup
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

wheel: setup
	$(BIN)/python -m pip wheel --no-deps --no-build-isolation -q -w dist .

clean:
	rm -rf build dist *.egg-info $(OUT) .pytest_cache .ruff_cache
