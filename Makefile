# The two commands of the README: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test demo bench clean

setup: $(STAMP)

# Reinstall when the dependency list changes.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,export]'
	touch $(STAMP)

# Debian's xvfb gives the viewer test a display (skipped where it cannot be installed).
test: setup
	command -v Xvfb > /dev/null || apt-get install -y -q xvfb > /dev/null 2>&1 \
	  || { apt-get update -q > /dev/null 2>&1 && apt-get install -y -q xvfb > /dev/null 2>&1; } || true
	$(BIN)/python -m pytest

# The robot's facts, the env benchmark,
# every shipped expert, the composite and the rule-switched baseline evaluated on unseen seeds.
demo: setup
	$(BIN)/skillswitch info
	$(BIN)/skillswitch bench env --seconds 2
	for skill in recovery trot pace bound gallop; do \
	  if [ -f policies/$$skill/policy.json ]; then $(BIN)/skillswitch eval $$skill --policy policies/$$skill --episodes 10 || exit 1; fi; \
	done
	if [ -f policies/multiskill/multiskill.json ]; then \
	  $(BIN)/skillswitch eval multiskill --policy policies/multiskill --episodes 10 && \
	  $(BIN)/skillswitch eval switching --policy policies --episodes 10; \
	fi

bench: setup
	$(BIN)/skillswitch bench env --json

clean:
	rm -rf $(VENV) build *.egg-info
