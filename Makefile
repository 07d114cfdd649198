# One entry point for users and CI: `make test` and `make reproduce` create .venv when it is
# missing and install the project into it. Nothing is assumed to be installed beforehand.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= runs

.PHONY: install test reproduce clean

install: $(STAMP)

# torch is installed first, pinned, so that pip takes the CPU build and never the CUDA one that a
# bare `torch` requirement would pull; pyproject.toml keeps a compatible range.
$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test,tensorboard,jax,ray]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The quick suite on every core; finished runs are skipped, so an interrupted `make reproduce`
# picks up where it stopped.
reproduce: $(STAMP)
	$(BIN)/clipdecay run quick --out $(OUT)
	$(BIN)/clipdecay report $(OUT)/quick --out $(OUT)/quick/report
	@echo "report: $(OUT)/quick/report/report.html"

clean:
	rm -rf $(VENV) build src/*.egg-info
