# Two commands do all the set-up on a fresh machine:
#   make demo   the paper's experiment through the emulated CAN drives (logs/run/: MCAP trial
#               logs, summary.json, the replayed report), then every
#               run of the paper in simulation with figures 4-7 and a report (logs/paper/)
#   make test   runs the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,vcan,notebook,study]'
	@# bytecode now, as pip writes it for an installed wheel: an editable install has none, and
	@# where PYTHONDONTWRITEBYTECODE is set no command writes it, so each compiled the package
	@# again (~0.3 s a command)
	$(BIN)/python -m compileall -q src firmware_sim
	touch $(STAMP)

.PHONY: demo test bench clean
demo: $(STAMP)
	$(BIN)/scara-hil run configs/paper.yaml --out logs/run/learning --overwrite
	$(BIN)/scara-hil replay logs/run/learning --report logs/run/learning/replay --overwrite --no-progress
	$(BIN)/scara-hil experiment configs/paper.yaml --out logs/paper --overwrite

# The vcan stage (tests/vcan/ on kernel SocketCAN, natively or in a micro-VM) runs where the
# machine allows it; VCAN_STAGE=required (CI) makes "cannot run here" a failure.
VCAN_STAGE ?= if-possible
test: $(STAMP)
	$(BIN)/python -m pytest
	.ci/vcan-stage $(if $(filter required,$(VCAN_STAGE)),,--if-possible)

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_can_cycle.py
	$(BIN)/python benchmarks/bench_cycle_paths.py
	$(BIN)/python benchmarks/bench_log.py
	$(BIN)/scara-hil bench configs/paper.yaml

clean:
	rm -rf $(VENV) logs/paper
