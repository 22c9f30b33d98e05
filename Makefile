# hydracam: `make demo` and `make test` are all a new machine needs.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check bench docs install clean toolchain

# pip's "Location '...' is ignored: it is neither a file nor a directory" lines are about this
# machine's pip configuration (an extra index without that package), not about the project:
# they are dropped; every other line, and pip's exit status, is kept.
PIP_QUIET = grep -v "^WARNING: Location '.*' is ignored: it is neither a file nor a directory\.$$" || true

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@{ $(BIN)/python -m pip install -q --upgrade pip 2>&1; echo $$? > $(VENV)/.pip_rc; } | $(PIP_QUIET)
	@test "$$(cat $(VENV)/.pip_rc)" = 0
	@echo "installing hydracam and its dependencies into $(VENV) (pip install -e '.[test]')"
	@{ $(BIN)/python -m pip install -q -e '.[test]' 2>&1; echo $$? > $(VENV)/.pip_rc; } | $(PIP_QUIET)
	@test "$$(cat $(VENV)/.pip_rc)" = 0
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/hydracam demo

# Tests in tiers (markers: tests/conftest.py): `make check` = unit + integration, the inner loop;
# `make test` = every tier (the acceptance criteria too), what .ci/run calls.  Three xdist workers
# on the two cores (the real-time, socket and QEMU-supervised tests wait on the wall clock for
# minutes at a fifth of a core: with two workers one core idled through them, 151 % CPU over the
# run), one xdist group each at a time (a module, or one parameter of a long one: module fixtures stay in
# one process), longest first in the order tests/conftest.py gives (hence no reorder); designs and
# builds come from the artefact store (build/cache, or HYDRACAM_CACHE), made once by whichever
# worker asks first.
PYTEST_WORKERS ?= 3
PYTEST_PAR = -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_PAR)

check: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_PAR) -m "unit or integration"

bench: $(STAMP)
	$(BIN)/hydracam bench

# docs/figures.json from build/demo and build/bench.json (what exists), then README.md and docs/*.md
docs: $(STAMP)
	$(BIN)/hydracam docs

# Optional cross-compiler, QEMU (processor-in-the-loop) and analysers for the firmware targets (Debian packages).
toolchain:
	apt-get update -qq
	apt-get install -y -qq --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck valgrind tmux clang libclang-rt-14-dev

clean:
	rm -rf build $(VENV) *.egg-info
