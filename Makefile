# Two commands do all the set-up on a fresh machine:
#   make run    create .venv, install hinfwalk, run the main job
#   make test   create .venv, install hinfwalk with its test extra, run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

UV     := uv==0.9.30

# uv installs the same pinned packages as pip in a fourth of the time (21 s against 77 s for the test extra on a
# fresh venv); where uv cannot be had, pip does it. The venv is made without pip (7 s less: uv needs none) and uv
# goes into $(VENV)/uv through the system pip; without those, the venv gets pip (ensurepip) and pip installs.
$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv --without-pip $(VENV)
	@if $(PYTHON) -m pip install --quiet --disable-pip-version-check --upgrade --target $(VENV)/uv '$(UV)' \
		>/dev/null 2>&1 && $(VENV)/uv/bin/uv pip install --quiet --compile-bytecode --python $(BIN)/python -e '.[test]'; \
	then :; \
	else \
		echo "uv did not install; pip does"; \
		$(BIN)/python -m ensurepip --upgrade >/dev/null \
			&& $(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'; \
	fi
	@touch $(STAMP)

.PHONY: install run test test-slow bench clean

install: $(STAMP)

run: $(STAMP)
	$(BIN)/hinfwalk reproduce --out out/paper

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4 --dist loadgroup

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4 --dist loadgroup -m slow || test $$? -eq 5  # 5: no slow tests collected

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

clean:
	rm -rf out .pytest_cache .hypothesis
