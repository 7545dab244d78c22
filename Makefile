# Two commands on a fresh machine: `make demo` runs a plan end to end, `make test` runs the tests.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
# The stamp is named after the content of what the environment is installed from, not compared by time: a clone,
# a checkout or a pull that rewrites those files unchanged gives them new times, and would reinstall for nothing.
INSTALLED_FROM := $(sort $(wildcard requirements/*.txt)) pyproject.toml
STAMP := $(VENV)/.installed-$(shell cat $(INSTALLED_FROM) | sha256sum | cut -c1-16)

.PHONY: setup serve demo test lint bench openapi compose-test clean

# PYTHONWARNINGS: setuptools warns on every editable install that folders named like the packages may shadow
# them; here those folders are the packages.
$(STAMP):
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements/dev.txt
	PYTHONWARNINGS=ignore $(PY) -m pip install --quiet --no-deps -e .
	$(PY) -m services.extractor.hand_model
	rm -f $(VENV)/.installed*
	touch $(STAMP)

setup: $(STAMP)

# Anonymous only without API keys, unless LVP_ALLOW_ANONYMOUS asks for it.
serve: $(STAMP)
	LVP_ALLOW_ANONYMOUS=$${LVP_ALLOW_ANONYMOUS:-$$(test -n "$$LVP_API_KEYS" && echo false || echo true)} \
		$(VENV)/bin/lvp serve

demo: $(STAMP)
	LVP_ALLOW_ANONYMOUS=true $(VENV)/bin/lvp demo --out out

test: lint $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy shared services

bench: $(STAMP)
	for script in bench/*.py; do $(PY) $$script || exit 1; done

openapi: $(STAMP)
	$(PY) scripts/export_openapi.py

compose-test: $(STAMP)
	bash scripts/compose_test.sh

clean:
	rm -rf $(VENV) data out .lvp
