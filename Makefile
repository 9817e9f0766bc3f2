# npts_ros: `make demo` runs the main job on the sample bag, `make test` runs the tests.
# Both create .venv with everything needed; nothing has to be installed by hand.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Every ROS process started from here stays on loopback, on a domain of its own run: one
# per make invocation, drawn from the PID of make's shell in 100-200 (as test/conftest.py
# does), so two demos on one machine do not see each other. Give ROS_DOMAIN_ID to choose
# one, e.g. `make demo ROS_DOMAIN_ID=42` or `ROS_DOMAIN_ID=42 make demo`.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
ifeq ($(origin ROS_DOMAIN_ID),undefined)
ROS_DOMAIN_ID := $(shell echo $$(( $$$$ % 101 + 100 )))
endif
export ROS_DOMAIN_ID

.PHONY: all venv test test-unit test-ros demo bench modes sample-bag sample-bag-3d clean

all: test

venv: $(STAMP)

$(STAMP): setup.py setup.cfg requirements.txt package.xml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

test-unit: $(STAMP)
	$(PY) -m pytest -q -m 'not ros'

test-ros: $(STAMP)
	$(PY) -m pytest -q -m ros

demo: $(STAMP)
	@echo "make demo: ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) (this run's own domain)"
	$(PY) -m npts_ros demo

modes: $(STAMP)
	$(PY) -m npts_ros modes

# The package's bytecode first, as pip and colcon leave an installed package (this machine
# sets PYTHONDONTWRITEBYTECODE, so imports would compile npts_ros at every start otherwise).
bench: $(STAMP)
	$(PY) -m compileall -q npts_ros bench
	$(PY) -m bench

# Regenerates bags/arterial_b70 (deterministic; see bags/README.md).
sample-bag: $(STAMP)
	rm -rf bags/arterial_b70
	$(PY) -m npts_ros synth -o bags/arterial_b70 --duration 60 --rate 400 \
		--road-class B --speed-kmh 70 --seed 2026 --with-measured --brake 30 8 -15

sample-bag-3d: $(STAMP)
	rm -rf bags/corner_pothole_b30
	$(PY) -m npts_ros synth -o bags/corner_pothole_b30 --duration 20 --rate 400 \
		--road-class B --speed-kmh 30 --seed 2026 --with-measured --corner 3 10 25 \
		--pothole 0.04 0.6 15 right

clean:
	rm -rf $(VENV) build install log *.egg-info .pytest_cache
