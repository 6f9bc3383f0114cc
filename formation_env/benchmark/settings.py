"""Which env settings each benchmark row is scored at, and whether its comparison is fair.

A trained model records the settings it was made at in its sidecar
(``settings``, see :mod:`.sb3`): the variant, the config overrides it was
evaluated and selected at (``overrides``, e.g. ``{"substeps": 5,
"max_cycles": 1200}``), the training env's overrides and the split episodes
that selected it. :func:`plan_rows` turns the policies of a benchmark into
rows, one (policy, settings) pair each:

| policy | scored at |
|---|---|
| a model with recorded settings | its recorded ``overrides``, then ``--set`` on top |
| a policy without (``baseline``, ``zero``, a callable, a model without sidecar settings) | every settings group of the run, so it sits beside each model at that model's settings; with no recorded settings in the run: the variant's own settings plus ``--set`` |

A policy without settings that is scored in several groups gets one row per
group, labelled ``<policy>@<settings>`` (e.g.
``baseline@max_cycles=1200+substeps=5``); with one group the label is the
plain one. ``horizon`` (``--horizon``) applies last, to every row.

Every row then says (:func:`row_info`) its decision interval, horizon, split,
episode range and settings, what the model was trained at, whether the
episodes are held out from its selection, and which row its ratios are taken
against: the reference policy's row **at the same settings**. A row whose
settings differ from its model's recorded ones (a ``--set`` or ``--horizon``
that changes them, another variant than the one it was trained on), or that
has no reference row at its settings, is *marked*: ``settings_match`` false
and a ``warnings`` entry that names the difference, in every output.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from ..registration import make_config, variant_name
from ..variants import VERSION


def parse_set(text: str) -> tuple[str, object]:
    """``"key=value"`` → (key, value) for ``--set``; the value is read as JSON when it parses.

    ``substeps=5`` → ``("substeps", 5)``, ``theta_ref=null`` → ``None``,
    ``anchored=true`` → ``True``, ``formation=triangle`` → ``"triangle"``;
    a dotted key sets one field of a nested override: ``rewards.collision=50``.
    """
    if not isinstance(text, str) or "=" not in text:
        raise ValueError(f"--set expects key=value (e.g. substeps=5), got {text!r}.")
    key, raw = (part.strip() for part in text.split("=", 1))
    if not key:
        raise ValueError(f"--set {text!r}: the key before '=' is empty.")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value


def sets_to_overrides(pairs) -> dict:
    """A list of (key, value) from :func:`parse_set` (or a dict) → nested config overrides."""
    items = pairs.items() if isinstance(pairs, dict) else pairs
    out: dict = {}
    for key, value in items:
        if not isinstance(key, str) or not key:
            raise ValueError(f"A setting's key must be a non-empty string, got {key!r}.")
        head, _, sub = key.partition(".")
        if head == "name":
            raise ValueError("--set name=...: a config's name is its variant's and cannot be set; "
                             "register a variant of your own (register_variant) for another name.")
        if sub:
            nested = out.setdefault(head, {})
            if not isinstance(nested, dict):
                raise ValueError(f"--set {key}: {head!r} is set as a whole already; set either {head}=... "
                                 f"or {head}.<field>=..., not both.")
            nested[sub] = value
        elif isinstance(out.get(head), dict) and not isinstance(value, dict):
            raise ValueError(f"--set {key}: its fields are set already ({head}.<field>=...).")
        else:
            out[head] = value
    return out


def merge_overrides(base: dict, top: dict) -> dict:
    """``base`` with ``top`` on top; dict values (``rewards``) are merged field by field."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out


def canonical(overrides: dict) -> str:
    """A stable text of an overrides dict (the identity of a settings group)."""
    return json.dumps(overrides, sort_keys=True, default=repr)


def _text(v) -> str:
    return v if isinstance(v, str) else json.dumps(v, default=repr)


def settings_tag(overrides: dict) -> str:
    """``{"substeps": 5, "max_cycles": 1200}`` → ``"max_cycles=1200+substeps=5"`` (for labels)."""
    parts = []
    for k in sorted(overrides):
        v = overrides[k]
        if isinstance(v, dict):
            parts += [f"{k}.{f}={_text(v[f])}" for f in sorted(v)]
        else:
            parts.append(f"{k}={_text(v)}")
    return "+".join(parts) or "variant"


def describe(overrides: dict) -> str:
    """Human text of overrides: ``"max_cycles=1200, substeps=5"`` or ``"the variant's"``."""
    return settings_tag(overrides).replace("+", ", ") if overrides else "the variant's"


def differences(applied: dict, recorded: dict) -> list[str]:
    """What differs between two overrides dicts, as ``"key: applied (trained at recorded)"`` texts."""
    out = []
    for k in sorted(set(applied) | set(recorded)):
        a, r = applied.get(k, "the variant's"), recorded.get(k, "the variant's")
        if canonical({"v": a}) != canonical({"v": r}):
            out.append(f"{k}: {a!r} here, trained at {r!r}")
    return out


@dataclass
class Row:
    """One benchmark row: a policy at one settings group.

    | field | meaning |
    |---|---|
    | spec, label | the policy spec and the row's label |
    | group | the overrides of its settings group (before ``horizon``) |
    | recorded | the model's sidecar ``settings`` (None: the policy records none) |
    """

    spec: object
    label: str
    group: dict
    recorded: dict | None = None
    base_label: str = ""
    notes: list = field(default_factory=list)


def plan_rows(specs: list, labels: list[str], recorded: list, sets: dict) -> list[Row]:
    """The rows of a benchmark (see the module table); ``recorded[i]`` is spec i's settings or None."""
    groups: list[dict] = []
    for rec in recorded:
        if rec is not None:
            g = merge_overrides(dict(rec.get("overrides") or {}), sets)
            if all(canonical(g) != canonical(h) for h in groups):
                groups.append(g)
    if not groups:
        groups = [dict(sets)]
    rows: list[Row] = []
    for spec, label, rec in zip(specs, labels, recorded):
        if rec is not None:
            rows.append(Row(spec, label, merge_overrides(dict(rec.get("overrides") or {}), sets), rec, label))
            continue
        for g in groups:
            tagged = label if len(groups) == 1 else f"{label}@{settings_tag(g)}"
            rows.append(Row(spec, tagged, g, None, label))
    return rows


def reference_spec_index(specs: list, recorded: list) -> int:
    """The policy ratios refer to: ``baseline`` if given, else the first without recorded settings, else the first."""
    for i, s in enumerate(specs):
        if isinstance(s, str) and s == "baseline":
            return i
    return next((i for i, r in enumerate(recorded) if r is None), 0)


def row_info(row: Row, variant: str, overrides: dict, start: int, episodes: int,
             reference: str | None) -> dict:
    """What a row states about itself on ``variant`` at the final ``overrides`` (see the module docs)."""
    cfg = make_config(variant, **overrides)
    info = {
        "overrides": overrides, "settings": describe(overrides),
        "decision_dt": float(cfg.decision_dt), "max_cycles": int(cfg.max_cycles),
        "horizon_s": float(cfg.decision_dt * cfg.max_cycles),
        "split": f"{variant}-v{VERSION}", "episodes": [int(start), int(start + episodes - 1)],
        "trained": None, "settings_match": None, "held_out": None, "reference": reference,
        "warnings": [],
    }
    rec = row.recorded
    if rec is not None:
        trained_variant = rec.get("variant")
        info["trained"] = {"variant": trained_variant, "overrides": rec.get("overrides") or {},
                           "train_overrides": rec.get("train_overrides"), "selected_on": rec.get("selected_on")}
        diffs = differences(overrides, dict(rec.get("overrides") or {}))
        same_variant = trained_variant is None or variant_name(trained_variant) == variant
        if not same_variant:
            diffs.insert(0, f"variant: {variant} here, trained on {trained_variant}")
        info["settings_match"] = not diffs
        info["warnings"] += [f"not at its recorded settings: {d}" for d in diffs]
        sel = rec.get("selected_on")
        if sel is not None and same_variant:
            a, b = sel
            info["held_out"] = not (start < b and a < start + episodes)
            if not info["held_out"]:
                info["warnings"].append(f"not held out: split episodes {a}-{b - 1} selected this model "
                                        f"(score from episode {b} on with start={b})")
    if reference is None:
        info["warnings"].append("no reference row at these settings: its ratios are left blank")
    return info
