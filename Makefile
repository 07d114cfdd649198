# One entry point for users and CI: `make test` and `make reproduce` create .venv when it is
# missing and install the project into it. Nothing is assumed to be installed beforehand.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= runs

# Python writes each module's bytecode at its first import, and every later process reads it. Where
# the environment sets PYTHONDONTWRITEBYTECODE (as this project's CI machine does), every process
# (each test worker, grid worker and CLI call) would compile jax, torch and SB3 from source again:
# importing the two engines took about 20 s without bytecode and 8 s with it (docs/development.md).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: install test reproduce reproduce-classic clean

install: $(STAMP)

# torch is installed first, pinned, so that pip takes the CPU build and never the CUDA one that a
# bare `torch` requirement would pull; pyproject.toml keeps a compatible range. --no-compile: Python
# compiles a module on its first import instead of pip compiling every file of every package up front.
$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile torch==2.13.0
	$(BIN)/python -m pip install --quiet --no-compile -e '.[all,test]'
	touch $(STAMP)

# Every core (pytest-xdist); the tests that start several compiling processes (Ray, two-worker grids,
# Ctrl-C, the compile cache) carry xdist_group("many-processes") and run one after another on one
# worker (docs/development.md, "Tests"). The unit tier alone: pytest -m "not slow".
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadgroup --durations=20

# The quick suite on every core; finished runs are skipped, so an interrupted `make reproduce`
# picks up where it stopped.
reproduce: $(STAMP)
	$(BIN)/clipdecay run quick --out $(OUT)
	$(BIN)/clipdecay report $(OUT)/quick --out $(OUT)/quick/report
	@echo "report: $(OUT)/quick/report/report.html"

# The classic-control part of the paper's grid (CartPole-v1, Acrobot-v1, Pendulum-v0; 3 schedules x
# 10 seeds; both suites) on the jax engine, and its report checked cell by cell against the committed
# results/report/table1.csv. About 45 minutes on two cores at the jax engine's measured group speeds
# (docs/performance.md); resumable like `reproduce`.
reproduce-classic: $(STAMP)
	$(BIN)/clipdecay run paper --envs CartPole-v1 Acrobot-v1 Pendulum-v0 --seeds 10 --engine jax --out $(OUT)
	$(BIN)/clipdecay run paper-modern --envs CartPole-v1 Acrobot-v1 Pendulum-v0 --seeds 10 --engine jax --out $(OUT)
	$(BIN)/clipdecay report $(OUT) --out $(OUT)/report --reference results/report/table1.csv
	@echo "report: $(OUT)/report/report.html"

clean:
	rm -rf $(VENV) build src/*.egg-info
