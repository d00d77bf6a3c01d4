# Developer and CI entry points for pwlreduce.

PYTHON      ?= python3
VENV        ?= .venv
VENV_PY     := $(VENV)/bin/python
STAMP       := $(VENV)/.installed
# the compiled kernel (numba's cache and the ahead-of-time module), built once after installing
# and again when the kernel or its caller changes
WARM        := $(VENV)/.warm
KERNELS     := $(addprefix src/pwlreduce/engine/,_kernels.py exact.py _regions.py _jit.py _aot.py)
PYTEST_ARGS ?=

# Command run by `make demo`: every computed figure of the paper, its data and the claims
# report (report.md, report.html) into demo-output/.
DEMO_CMD ?= $(VENV)/bin/pwlreduce reproduce --out demo-output

BENCH_SCRIPTS := $(wildcard bench/*.py)

.PHONY: venv warmup test demo bench clean

venv: $(STAMP)

warmup: $(WARM)

$(STAMP): pyproject.toml
	test -x $(VENV_PY) || $(PYTHON) -m venv $(VENV)
	$(VENV_PY) -m pip install --upgrade pip
	$(VENV_PY) -m pip install -e '.[test]'
	touch $@

# compile the kernel now (JIT cache, then ahead of time), so that no command or test compiles it
$(WARM): $(STAMP) $(KERNELS)
	$(VENV)/bin/pwlreduce warmup
	touch $@

test: $(WARM)
	$(VENV_PY) -m pytest -q $(PYTEST_ARGS)

demo: $(WARM)
	$(DEMO_CMD)

bench: $(WARM)
	@set -e; \
	if [ -z "$(BENCH_SCRIPTS)" ]; then echo "no bench/*.py scripts"; fi; \
	for script in $(BENCH_SCRIPTS); do \
		echo "==> $$script"; \
		$(VENV_PY) $$script; \
	done

clean:
	rm -rf $(VENV) build dist demo-output .pytest_cache .hypothesis .mypy_cache .ruff_cache src/pwlreduce/engine/_kernels_aot_*
	find . -name '*.egg-info' -prune -exec rm -rf {} +
	find . -name '__pycache__' -prune -exec rm -rf {} +

# -- lint and types ----------------------------------------------------------------------------
.PHONY: lint

LINT_STAMP := $(VENV)/.lint-installed

$(LINT_STAMP): $(STAMP)
	$(VENV_PY) -m pip install -e '.[test,lint]'
	touch $@

# ruff (lint rules and the formatter) and mypy, configured in pyproject.toml
lint: $(LINT_STAMP)
	$(VENV)/bin/ruff check src tests bench
	$(VENV)/bin/ruff format --check src tests
	$(VENV)/bin/mypy

# -- documentation and packaging -------------------------------------------------------------
.PHONY: docs dist-check

DOCS_STAMP := $(VENV)/.docs-installed

$(DOCS_STAMP): $(STAMP)
	$(VENV_PY) -m pip install -e '.[test,docs,dist]'
	touch $@

# The documentation site into build/site (fails on any warning); the tutorial and example pages
# are executed during the build (docs/hooks.py), the API reference comes from the docstrings.
docs: $(DOCS_STAMP)
	MPLBACKEND=Agg $(VENV)/bin/mkdocs build --strict

# Build the sdist and the wheel, install each into a fresh venv in a temp dir, smoke-test them.
dist-check: $(DOCS_STAMP)
	bash tools/dist_check.sh $(VENV_PY)
