# Set-up and the two commands of the README. As root on Debian/Ubuntu the
# system packages Open3D needs are installed with apt-get; otherwise they are
# listed for you to install.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# Open3D's Python module links libGL and OpenMP even when it draws nothing: all the ray-shaded
# RGB (render.engine: raycast, the default) and the labels need
RAYCAST_APT_PKGS := libgomp1 libgl1
# Open3D's offscreen renderer (render.engine: filament; the pose viewer): EGL and Mesa's drivers
FILAMENT_APT_PKGS := libusb-1.0-0 libegl1 libvulkan1 mesa-vulkan-drivers libgl1-mesa-dri
# the test suite also opens the headless pose viewer's HTML in Chromium and
# the interactive viewer on a virtual X display
TEST_APT_PKGS := chromium xvfb x11-utils
TRAJECTORY ?= trajectories/tunnel.yaml
OUT ?= out/tunnel
# the walk installs the system packages of the engine its trajectory names (render.engine)
ENGINE := $(shell sed -n 's/^[[:space:]]*engine:[[:space:]]*\([a-z]*\).*/\1/p' $(TRAJECTORY) 2>/dev/null | head -n 1)
APT_PKGS := $(RAYCAST_APT_PKGS) $(if $(filter filament,$(ENGINE)),$(FILAMENT_APT_PKGS))

.PHONY: walk test lint setup setup-test system-deps system-packages bench clean

walk: setup
	$(PY) -m mine_o3d.walk --trajectory $(TRAJECTORY) --out $(OUT) --overwrite

test: setup-test lint
	@$(MAKE) --no-print-directory system-deps APT_PKGS="$(FILAMENT_APT_PKGS) $(TEST_APT_PKGS)"
	$(PY) -m pytest -n 2 --dist loadgroup

# pyflakes, pycodestyle, import order and bugbear; the rules are in pyproject.toml
lint: $(VENV)/.installed-test
	$(PY) -m ruff check .

bench: setup
	$(PY) bench/labels.py --trajectory $(TRAJECTORY)

# the walk needs only the package; the tests add the extra "test" (pytest, ray, ruff, ...)
setup: system-deps $(VENV)/.installed
setup-test: setup $(VENV)/.installed-test

# the Debian packages `make walk` installs for $(TRAJECTORY)'s engine
system-packages:
	@echo $(APT_PKGS)

system-deps:
	@missing=""; for p in $(APT_PKGS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing system packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	  elif command -v dpkg-query >/dev/null; then \
	    echo "mine_o3d needs these Debian packages:$$missing"; \
	    echo "install them with: sudo apt-get install$$missing"; exit 1; \
	  fi; \
	fi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $@

# panopticapi-lite is the reference the PQ tests compare with. It pins numpy<2 but runs on
# numpy 2; pip cannot say --no-deps inside an extra, so it is installed here, without its pins.
$(VENV)/.installed-test: $(VENV)/.installed pyproject.toml
	$(PY) -m pip install --quiet -e ".[test]"
	$(PY) -m pip install --quiet --no-deps panopticapi-lite==0.2.0
	touch $@

clean:
	rm -rf $(VENV) out .pytest_cache
