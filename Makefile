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
	$(BIN)/pip install --quiet -e '.[dev,export,sim2sim,study]'
	touch $(STAMP)

# Debian's xvfb gives the viewer test a display, and Debian's chromium opens the report page in a
# real browser (each test is skipped where its package cannot be installed).  Two pytest-xdist
# workers: the suite is mostly single-threaded simulation, and this machine has two cores; work
# stealing keeps both busy to the end, where the long training tests would leave one idle.
test: setup
	command -v Xvfb > /dev/null || apt-get install -y -q xvfb > /dev/null 2>&1 \
	  || { apt-get update -q > /dev/null 2>&1 && apt-get install -y -q xvfb > /dev/null 2>&1; } || true
	command -v chromium > /dev/null || apt-get install -y -q chromium > /dev/null 2>&1 \
	  || { apt-get update -q > /dev/null 2>&1 && apt-get install -y -q chromium > /dev/null 2>&1; } || true
	$(BIN)/python -m pytest -n 2 --dist worksteal --durations=25

# The robot's facts, the env benchmark, every shipped expert, the composite and the rule-switched
# baseline evaluated on unseen seeds, then the paper's evaluation as one page, report/index.html.
demo: setup
	$(BIN)/skillswitch info
	$(BIN)/skillswitch bench env --seconds 2
	for skill in recovery trot pace bound gallop; do \
	  if [ -f policies/$$skill/policy.json ]; then $(BIN)/skillswitch eval $$skill --policy policies/$$skill --episodes 10 || exit 1; fi; \
	done
	if [ -f policies/multiskill/multiskill.json ]; then \
	  $(BIN)/skillswitch eval multiskill --policy policies/multiskill --episodes 10 && \
	  $(BIN)/skillswitch eval switching --policy policies --episodes 10 && \
	  $(BIN)/skillswitch report --policies policies --out report && \
	  echo "the report: report/index.html"; \
	fi

bench: setup
	$(BIN)/skillswitch bench env --json
	$(BIN)/skillswitch bench learner --json

clean:
	rm -rf $(VENV) build *.egg-info
