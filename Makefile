# SpherePilot: the two commands a newcomer types are `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test wheel-check soak bench fuzz lint venv clean mavproxy-check results fullstack-mc \
	realtime-check browser web-demo

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test,lint]"
	touch $(STAMP)

venv: $(STAMP)

# The main job: the simulator and the onboard service as processes, experiment 1 with F-AIHSMC
# flown over MAVLink by the ground station (lockstep), the indicator table with the paper's values.
demo: $(STAMP)
	$(BIN)/spherepilot-gcs demo --exp 1 --controller fai-hsmc

# Two phases: 2 pytest-xdist workers (one per core; by module, so a module's shared stack starts
# once) for all but the load-sensitive tests, then those alone (marked `alone`: they time the wall
# clock, or their figures move with a neighbour's load). Plain `pytest` runs all in one process.
test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadscope -m "not soak and not alone"; p=$$?; \
	$(BIN)/python -m pytest -m alone; w=$$?; \
	test $$p -eq 0 -a $$w -eq 0

# The robot's install path: build the wheel, install it into a fresh venv outside the checkout,
# run the three programs and one desk experiment from an empty folder (.ci/wheel-check; CI runs it).
wheel-check: $(STAMP)
	PYTHON=$(PYTHON) VENV_PYTHON=$(BIN)/python .ci/wheel-check

# Debian's chromium for the browser test (tests/integration/test_web_browser.py installs it
# the same way when it runs as root and finds none).
browser:
	command -v chromium >/dev/null || { apt-get update -q && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium; }

# The browser ground station on the simulated stack (lockstep at real time, the paper's
# course): open the printed address, arm, fly experiment 1, browse the runs; Ctrl-C stops all.
WEB_PORT ?= 8080
web-demo: $(STAMP)
	$(BIN)/spherepilot-gcs demo --web --port $(WEB_PORT)

# The simulated-hour soak (tests/faults/test_soak.py): SOAK_SIM_S=7200 make soak for two hours.
soak: $(STAMP)
	$(BIN)/python -m pytest -m soak -s tests/faults/test_soak.py

bench: $(STAMP)
	$(BIN)/python -m bench.run

# Hostile inputs against the real parts (bench/fuzz): MAVLink datagrams, CAN frames, Xbus and
# NMEA bytes, configuration and gains files; counts, crashes and max |torque| per target
# (1 min 45 s measured at a load of 5-10 on 2 cores). make test keeps the short property-based tests/unit/fuzz.
FUZZ_BUDGET ?= 200000
fuzz: $(STAMP)
	$(BIN)/python -m bench.fuzz --budget $(FUZZ_BUDGET)

# The three paper experiments x four controllers through the whole stack on the wall clock
# (serve --realtime + onboard run + gcs run, truth log), then again beside a CPU hog of one
# core (12 min measured: 6.0 quiet + 6.1 beside the hog; bench/realtime_check.py, reports in
# bench/realtime-*.json).
realtime-check: $(STAMP)
	$(BIN)/python -m bench.realtime_check --json bench/realtime-quiet.json; q=$$?; \
	$(BIN)/python -m bench.realtime_check --hog --json bench/realtime-hog.json; h=$$?; \
	test $$q -eq 0 -a $$h -eq 0

# docs/results.md and docs/figures/: compare, ablate and robustness on the desk (~10 min: the last
# run took 588 s, docs/results.json wall_s; far longer on a busy machine: 14 min at a load of
# 10 for all but the last two robustness families; uses docs/gains/<controller>.toml if present).
results: $(STAMP)
	$(BIN)/python -m results_generator

# The full-stack Monte Carlo (issue 12): `demo` for experiments 1-3 x the four controllers x
# SEEDS seeds with docs/gains, each a simulator + onboard + ground-station process set, lost
# robots judged on the simulator's truth (20-40 s a run: 17 min for 36 runs measured on 2 busy
# cores; JOBS=2 on 2 free cores). Writes fullstack-mc/report.json (+ the catalog of the runs);
# exit 1 if any robot was lost.
SEEDS ?= 3
BASE_SEED ?= 0
JOBS ?= 1
fullstack-mc: $(STAMP)
	$(BIN)/spherepilot-gcs fullstack-mc --seeds $(SEEDS) --base-seed $(BASE_SEED) \
		--jobs $(JOBS) --gains-dir docs/gains --out fullstack-mc

# MAVProxy (and its opencv/vtk dependencies) in .venv, then the MAVProxy flight test.
mavproxy-check: $(STAMP)
	$(BIN)/python -m pip install --quiet MAVProxy
	$(BIN)/python -m pytest -q tests/integration/test_mavproxy.py

# A SocketCAN vcan link for the simulator and the tests (root; fails with the reason where the
# kernel has no vcan): then SPHEREPILOT_TEST_CAN=socketcan:$(VCAN) make test.
VCAN ?= vcan0
.PHONY: vcan
vcan:
	sh deploy/vcan-up.sh $(VCAN)

lint: $(STAMP)
	$(BIN)/ruff check onboard ground sim_bridge paper results_generator tests bench examples
	$(BIN)/mypy
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
