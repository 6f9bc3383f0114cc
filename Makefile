# The two commands (README): `make run` and `make test`. Each builds .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The oldest supported gymnasium and pettingzoo (pyproject's ranges), with AgileRL (which
# needs pettingzoo < 1.27) on the CPU torch.
COMPAT_VENV  ?= .venv-compat
COMPAT_STAMP := $(COMPAT_VENV)/.installed
COMPAT_PINS  := "gymnasium==1.2.*" "pettingzoo==1.26.*"
# What needs neither SB3 nor the PettingZoo registry (1.26 has none): the core, the
# baseline, the envs through formation_v0 and the Gymnasium registry, rendering; AgileRL.
COMPAT_TESTS := tests/core tests/baselines tests/hardening/test_validation.py \
                tests/hardening/test_edge_cases.py tests/test_rendering.py \
                tests/test_registration.py tests/test_conventions.py \
                tests/integrations/test_agilerl.py
# RLlib (which pins gymnasium 1.2.2), Ray, TorchRL and BenchMARL on the CPU torch; the
# throughput peers (MPE2, VMAS), timed once in a quick run so that a rename is caught.
INTEG_VENV  ?= .venv-integrations
INTEG_STAMP := $(INTEG_VENV)/.installed
INTEG_TESTS := tests/integrations/test_ray_backend.py tests/integrations/test_ray_hook.py \
               tests/integrations/test_rllib.py tests/integrations/test_torchrl.py \
               tests/integrations/test_benchmarl_actor.py
CPU_TORCH   := -c examples/constraints-cpu.txt
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
export MPLBACKEND := Agg

.PHONY: run test test-compat test-integrations test-portable lint install bench clean docs browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	# The CPU build of torch first, or pip pulls a multi-GB CUDA build for stable-baselines3.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet $(CPU_TORCH) -e ".[train,dev,report,docs]"
	touch $(STAMP)

$(COMPAT_STAMP): pyproject.toml
	$(PYTHON) -m venv $(COMPAT_VENV)
	$(COMPAT_VENV)/bin/pip install --quiet torch==2.13.0
	$(COMPAT_VENV)/bin/pip install --quiet $(CPU_TORCH) $(COMPAT_PINS) -e ".[dev,agilerl]"
	touch $(COMPAT_STAMP)

$(INTEG_STAMP): pyproject.toml
	$(PYTHON) -m venv $(INTEG_VENV)
	$(INTEG_VENV)/bin/pip install --quiet torch==2.13.0
	$(INTEG_VENV)/bin/pip install --quiet $(CPU_TORCH) -e ".[dev,train,rllib,torchrl,benchmarl,compare]"
	touch $(INTEG_STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/formation-env reproduce --out results

# ruff, the suite on the newest versions, the oldest supported ones, the MARL libraries.
# The compat and integration venvs are built in the background while the main suite runs
# (their log: .venvs-build.log); a failed build fails the target after the suite.
test: lint $(STAMP) browser
	@$(MAKE) --no-print-directory -j2 $(COMPAT_STAMP) $(INTEG_STAMP) > .venvs-build.log 2>&1 & builder=$$!; \
	$(BIN)/python -m pytest -q -n auto; suite=$$?; \
	wait $$builder; built=$$?; \
	if [ $$built -ne 0 ]; then cat .venvs-build.log; echo "building the compat/integration venvs failed"; fi; \
	[ $$suite -eq 0 ] && [ $$built -eq 0 ]
	$(MAKE) test-portable
	$(MAKE) test-compat
	$(MAKE) test-integrations

lint: $(STAMP)
	$(BIN)/ruff check .

# The documentation site: the generated variant pages must be current, then MkDocs --strict
# (a broken link, a missing page or a bad reference fails).
docs: $(STAMP)
	$(BIN)/python docs/gen/pages.py --check
	$(BIN)/mkdocs build --strict --quiet

# Debian's headless Chromium and its driver for tests/test_docs_site.py (no browser download).
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; }

# The stored numbers again, with this host's instruction sets out of the picture: numpy's
# SIMD dispatch above its baseline switched off, numba compiled for a generic x86-64 CPU,
# glibc's FMA/AVX builds of its maths deselected. Every number must come out the same.
PORTABLE_TESTS := tests/core/test_math.py tests/benchmark/test_reference.py \
                  tests/core/test_metrics.py::test_the_compiled_shape_fit_gives_numpys_numbers \
                  tests/test_reproduce.py::test_the_stored_reproduction_table_is_reproduced_exactly \
                  tests/core/test_fast_paths.py tests/baselines/test_numba_policy.py \
                  tests/baselines/test_safety.py::test_the_compiled_filter_gives_the_numpy_numbers
NPY_DISPATCHED = $$($(BIN)/python -c "import numpy._core._multiarray_umath as m; \
                   print(' '.join(f for f in m.__cpu_dispatch__ if m.__cpu_features__.get(f)))")
test-portable: $(STAMP)
	NPY_DISABLE_CPU_FEATURES="$(NPY_DISPATCHED)" NUMBA_CPU_NAME=generic \
	GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX512F,-AVX2,-FMA,-AVX \
	$(BIN)/python -m pytest -q -n auto -p no:cacheprovider $(PORTABLE_TESTS)

test-compat: $(COMPAT_STAMP)
	$(COMPAT_VENV)/bin/python -c "import gymnasium, pettingzoo; print('compat: gymnasium', gymnasium.__version__, 'pettingzoo', pettingzoo.__version__)"
	$(COMPAT_VENV)/bin/python -m pytest -q $(COMPAT_TESTS)

test-integrations: $(INTEG_STAMP)
	RAY_USAGE_STATS_ENABLED=0 $(INTEG_VENV)/bin/python -m pytest -q $(INTEG_TESTS)
	$(INTEG_VENV)/bin/python benchmarks/throughput.py --quick --peers-only

bench: $(STAMP)
	$(BIN)/pip install --quiet -e ".[compare]"
	$(BIN)/python benchmarks/throughput.py

clean:
	rm -rf $(VENV) $(COMPAT_VENV) $(INTEG_VENV) results site
