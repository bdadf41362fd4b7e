# Every target bootstraps .venv itself: on a fresh clone `make demo` and `make test` are all a user types.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check -q

.PHONY: demo test bench install clean

$(VENV)/.installed-base: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -e .
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed-base
	$(PIP) install -e '.[test]'
	# MAVProxy without its GUI dependencies: the wp/param/cmdlong modules need only pymavlink and pyserial
	$(PIP) install --no-deps 'mavproxy>=1.8'
	touch $@

$(VENV)/.installed-bench: $(VENV)/.installed-test
	$(PIP) install -e '.[bench]'
	touch $@

install: $(VENV)/.installed-base

demo: $(VENV)/.installed-base
	$(VENV)/bin/swarm demo

test: $(VENV)/.installed-test
	$(VENV)/bin/ruff check .
	@# the suite starts hundreds of Python processes: each compiles the project once into __pycache__
	@# instead of every time, even where the environment sets PYTHONDONTWRITEBYTECODE
	env -u PYTHONDONTWRITEBYTECODE $(PY) -m pytest -q -n 2 --dist loadgroup

bench: $(VENV)/.installed-bench
	@for b in bench/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
