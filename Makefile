# Two commands do all the set-up on a fresh machine:
#   make run    create .venv, install hinfwalk, run the main job
#   make test   create .venv, install hinfwalk with its test extra, run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

.PHONY: install run test test-slow bench clean

install: $(STAMP)

run: $(STAMP)
	$(BIN)/hinfwalk reproduce --out out/paper

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4 -m slow || test $$? -eq 5  # 5: no slow tests collected

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf out .pytest_cache .hypothesis
