# Two commands do everything on a fresh machine:
#   make demo   - install, then train -> eval -> export -> predict on the synthetic ramp default
#   make test   - install, then the Python suite and the C++ build + tests
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo test test-python test-cpp bench accuracy model model-pedestrian

$(STAMP): pyproject.toml runtime/pyproject.toml runtime/research/pyproject.toml
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q torch==2.13.0
	$(VENV)/bin/pip install -q -e ./runtime -e ./runtime/research -e ".[dev,plot]"
	touch $(STAMP)

install: $(STAMP)

demo: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" bash scripts/demo.sh

# The C++ build first: the Python suite then also checks exports in the built C++ runtime.
test: test-cpp test-python

test-python: install
	$(VENV)/bin/pytest

test-cpp: install
	PYTHON="$(CURDIR)/$(PY)" bash cpp/build_and_test.sh

# Re-make the shipped models from their presets (what models/ and the runtime package hold).
model: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" bash scripts/ship_model.sh highway

model-pedestrian: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" bash scripts/ship_model.sh pedestrian

bench: install
	$(PY) -m bench.latency

accuracy: install
	$(PY) -m studies.accuracy --workers 2
