# hop: two commands do everything on a fresh machine:
#   make demo   the simulated robot hopping to commanded heights
#   make test   the whole test suite
# Each target creates or updates .venv from requirements.txt by itself.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hop-installed
PACKAGES := src/hop_vmc src/hop_height src/hop_sim src/hop_driver

# Fast DDS must not multicast out of this machine; a user's own setting wins.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: all venv test test-inner demo calibrate clean

all: test

$(STAMP): requirements.txt $(foreach p,$(PACKAGES),$(p)/setup.py $(p)/package.xml)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -r requirements.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation $(foreach p,$(PACKAGES),-e $(p))
	touch $(STAMP)

venv: $(STAMP)

# Tests run in a private network namespace with only loopback where the machine allows it
# (root), so that nothing can leave the machine whatever DDS does; otherwise directly.
test: venv
	@if unshare -n true 2>/dev/null; then \
	  unshare -n sh -c 'ip link set lo up && exec $(MAKE) -s test-inner'; \
	else \
	  $(MAKE) -s test-inner; \
	fi

test-inner:
	$(BIN)/python -m pytest tests -q -p no:cacheprovider

calibrate: venv
	$(BIN)/hop-calibrate --plot docs/height_map.png

demo: venv
	$(BIN)/hop-calibrate --output build/demo/height_map.yaml --plot build/demo/height_map.png

clean:
	rm -rf build install log $(VENV)
