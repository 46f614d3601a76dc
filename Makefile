# rtcompare: the two commands of the README.
#   make report   set up (if needed), then write the default quality report into reports/latest/
#   make test     set up (if needed), then run the test suite
# Set-up is idempotent and silent when everything is already there.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rtcompare-installed
# Extra pytest arguments, e.g. `make test PYTEST_ARGS="-m 'not slow'"`.
PYTEST_ARGS ?=

.PHONY: report test setup system-deps clean-venv

report: setup
	@$(VENV)/bin/rtcompare report

test: setup
	@$(PY) -m pytest $(PYTEST_ARGS)

setup: system-deps $(STAMP)

system-deps:
	@sh tools/system-deps.sh

$(PY):
	@$(PYTHON) -m venv $(VENV)

# Re-install only when the package metadata changes; the install is editable,
# so source edits need no re-install.
$(STAMP): pyproject.toml | $(PY)
	@echo "rtcompare: installing the package and its dependencies into $(VENV) ..."
	@$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]' 2>&1 \
		| grep -v -e "^WARNING: Location 'file:" || true
	@$(PY) -c "import rtcompare" && touch $@

clean-venv:
	rm -rf $(VENV)
