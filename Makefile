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

.PHONY: report test setup system-deps clean-venv constraints

report: setup
	@$(VENV)/bin/rtcompare report

test: setup
	@$(PY) -m pytest $(PYTEST_ARGS)

setup: system-deps $(STAMP)

system-deps:
	@sh tools/system-deps.sh

$(PY):
	@$(PYTHON) -m venv $(VENV)

# Re-install only when the package metadata or the pinned versions change; the install
# is editable, so source edits need no re-install. constraints.txt pins every package
# to the versions the references and thresholds were made with.
$(STAMP): pyproject.toml constraints.txt | $(PY)
	@echo "rtcompare: installing the package and its dependencies into $(VENV) ..."
	@$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[test]' 2>&1 \
		| grep -v -e "^WARNING: Location 'file:" || true
	@$(PY) -c "import rtcompare" && touch $@

clean-venv:
	rm -rf $(VENV)

# Rewrite constraints.txt from what the virtualenv holds now (after a deliberate upgrade).
constraints: setup
	@{ sed -n '/^#/p' constraints.txt; $(PY) -m pip freeze --disable-pip-version-check --exclude-editable | grep -v '^rtcompare'; } > constraints.txt.new && mv constraints.txt.new constraints.txt
	@echo "rtcompare: constraints.txt rewritten; run 'make test' and commit it with the reason"
