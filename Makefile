# Two commands on a fresh machine: `make demo` runs a plan end to end, `make test` runs the tests.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup serve demo test lint bench openapi compose-test clean

$(STAMP): requirements/*.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements/dev.txt
	$(PY) -m pip install --quiet --no-deps -e .
	$(PY) -m services.extractor.hand_model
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
