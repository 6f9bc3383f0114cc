"""The compiled step's layout table (formation_env.core.kernel_layout): one source for both sides."""

import re
import types
from pathlib import Path

import numpy as np
import pytest

from formation_env.core import (
    OBSERVATION_FIELDS,
    REWARD_TERMS,
    FormationWorld,
    accel,
    kernel_layout,
)
from formation_env.core.dynamics import ROBOT_MODELS
from formation_env.core.kernel_layout import (
    OBSERVE,
    POLICY_AT,
    REWARD_CODES,
    SENSE,
    STEP_FLOATS,
    STEP_INTS,
    Slots,
)
from formation_env.core.kernel_layout import ROBOT_MODELS as MODEL_CODES
from formation_env.variants import VARIANTS

ROOT = Path(__file__).resolve().parents[2]


def test_pack_reads_every_slot_by_name_and_refuses_a_missing_or_unknown_one():
    t = Slots("t", "a", ("b", 3), "c")
    assert t.at == (0, 1, 4) and t.size == 5
    packed = t.pack(a=1, b=[2, 3, 4], c=5)
    assert packed.tolist() == [1, 2, 3, 4, 5]
    assert {k: np.ravel(v).tolist() for k, v in t.unpack(packed).items()} == {"a": [1], "b": [2, 3, 4], "c": [5]}
    with pytest.raises(ValueError, match=r"missing slots \['c'\]"):
        t.pack(a=1, b=[2, 3, 4])
    with pytest.raises(ValueError, match=r"unknown slots \['d'\]"):
        t.pack(a=1, b=[2, 3, 4], c=5, d=6)
    with pytest.raises(ValueError, match="'b' takes 3 value"):
        t.pack(a=1, b=[2, 3], c=5)
    with pytest.raises(ValueError, match="has no slot 'x'"):
        t.index("x")


def test_adding_a_field_moves_every_later_slot_on_both_sides():
    """A field added anywhere in a table shifts the slots that the packing side writes and
    the reading side's index tuple alike, so a value is always read where it was written."""
    names = [(n, w) for n, w in zip(STEP_INTS.names, STEP_INTS.widths)]
    values = {n: np.arange(w) + 100 * k for k, (n, w) in enumerate(names)}
    for where in (0, 5, len(names)):
        grown = Slots("ic", *names[:where], "new_field", *names[where:])
        packed = grown.pack(new_field=-7, **values)
        assert packed[grown.at.new_field] == -7
        for n, w in names:  # what a kernel reads at grown.at.<name> is what was packed for it
            got = packed[getattr(grown.at, n):getattr(grown.at, n) + w]
            assert got.tolist() == np.ravel(values[n]).tolist()
        with pytest.raises(ValueError, match="missing slots"):  # a packer that forgets it fails
            grown.pack(**values)
    assert kernel_layout.DIGEST != int.from_bytes(b"x", "big")


def test_a_cache_built_with_another_layout_is_compiled_again():
    calls = []
    fake = types.SimpleNamespace(recompile=lambda: calls.append("kernel"), _cache=object())
    stale = types.ModuleType("stale")
    stale.layout_digest = lambda: kernel_layout.DIGEST + 1
    stale.kernel = fake
    assert kernel_layout.check_compiled(stale) is False and calls == ["kernel"]
    current = types.ModuleType("current")
    current.layout_digest = lambda: kernel_layout.DIGEST
    current.kernel = fake
    assert kernel_layout.check_compiled(current) is True and calls == ["kernel"]


@pytest.mark.skipif(not accel.numba_available(), reason="numba is in the base install")
def test_the_compiled_modules_were_built_with_this_layout():
    from baselines.potential_field import _policy_kernels

    for module in (accel.kernels(), _policy_kernels()):  # the entry points check (and recompile)
        assert module.layout_digest() == kernel_layout.DIGEST
        assert kernel_layout.check_compiled(module)


def test_the_tables_name_what_the_package_has():
    fields = {f.name: f for f in OBSERVATION_FIELDS}
    for name in OBSERVE.names:  # every field the compiled observe writes, at its own slot
        assert fields[name].kernel == OBSERVE.index(name)
    assert {f.name for f in OBSERVATION_FIELDS if f.kernel >= 0} == set(OBSERVE.names)
    terms = {t.name: t for t in REWARD_TERMS}
    assert all(terms[n].kernel == REWARD_CODES.index(n) for n in REWARD_CODES.names)
    assert all(ROBOT_MODELS[n].kernel == MODEL_CODES.index(n) for n in MODEL_CODES.names)
    assert {"position", "valid", "neighbours"} <= set(POLICY_AT.names)
    noisy = sorted((f for f in OBSERVATION_FIELDS if f.noise is not None), key=lambda f: f.noise)
    assert [f.name for f in noisy] == list(kernel_layout.SENSOR_NOISE.names)  # the draws' order


@pytest.mark.parametrize("variant", ["Tracking", "RandomObstacles", "LossyComms"])
def test_a_world_packs_its_config_where_the_kernel_reads_it(variant):
    cfg = VARIANTS[variant]()
    w = FormationWorld(cfg, batch_size=3, seed=0)
    w.reset()
    plan = w.plan
    ints, floats = STEP_INTS.unpack(plan.ic), STEP_FLOATS.unpack(plan.fc)
    assert ints["substeps"] == cfg.substeps and ints["max_cycles"] == cfg.max_cycles
    assert ints["obstacle_slots"] == cfg.obstacle_slots and ints["model"] == w.model.kernel
    assert floats["dt"] == cfg.dt and floats["robot_radius"] == cfg.robot_radius
    assert ints["obs_at"].tolist() == w.layout.kernel_starts.tolist()
    fields, starts = SENSE.buffer(3, w.n_agents, plan.slots, w.parts.shape[1] if w.n_obstacles else 0,
                                  cfg.neighbours is not None and not w.graph)
    assert ints["sense_ends"].tolist() == starts[1:len(SENSE.fields) + 1].tolist()
    assert [n for n, _ in fields][:len(SENSE.fields)] == list(SENSE.slots.names)


# Indexing a packed array with a literal number, a kernel code compared with one, or
# slot constants unpacked from a range: what the layout table replaces.
_LITERAL = re.compile(r"\b(?:ic|fc|at|par|codes|obs_at)\[\s*-?\d|\b(?:kernel|noise)=[0-9]|"
                      r"\b(?:c|model)\s*[!=]=\s*\d+(?![\d.])|=\s*range\(\d+\)\s*$", re.M)
_FILES = ["formation_env/core/plan.py", "formation_env/core/_numba_kernels.py",
          "formation_env/core/observation.py", "formation_env/core/rewards.py",
          "formation_env/core/dynamics.py", "formation_env/core/world.py",
          "baselines/_numba_policy.py", "baselines/potential_field.py"]


@pytest.mark.parametrize("path", _FILES)
def test_no_literal_slot_index_outside_the_layout_table(path):
    text = (ROOT / path).read_text()
    code = re.sub(r'"""[\s\S]*?"""', "", text)  # docstrings may show the table's examples
    hits = [m.group(0) for m in _LITERAL.finditer(code)]
    assert not hits, f"{path}: literal slot indices {hits}; index through formation_env.core.kernel_layout"


def test_the_lint_catches_a_literal_index():
    assert _LITERAL.search("    substeps = ic[0]\n") and _LITERAL.search("x = at[13] < 0\n")
    assert _LITERAL.search("                if c == 2:\n") and _LITERAL.search("(A, B, C) = range(3)\n")
    assert not _LITERAL.search("    substeps = ic[I.substeps]\n")
