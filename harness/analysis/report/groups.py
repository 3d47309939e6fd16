"""How a report groups runs: training runs into panels (task, network variant, flop budget,
optimizer label), control runs into configurations (plant, learner, settings), and the text
that says what differs between a learner's configurations."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence


def variant(document: dict) -> str:
    """A network variant's label: hidden nodes, activation, connectivity."""
    n = document["network"]
    return f"{n['n_in']}-{n['n_hidden']}-{n['n_out']} {n['activation']} {n['connectivity']}"


def _params_text(document: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted(document["optimizer"]["params"].items()))


def training_panels(documents: list[dict]) -> dict[tuple[str, str, float], dict[str, list[dict]]]:
    """Training runs by task, network variant and flop budget, then by optimizer label (its name,
    with its parameters when the panel has several settings of it)."""
    grouped: dict[tuple[str, str, float], list[dict]] = defaultdict(list)
    for d in documents:
        grouped[(d["task"]["name"], variant(d), d["budget"]["max_flops"])].append(d)
    panels: dict[tuple[str, str, float], dict[str, list[dict]]] = {}
    for key, runs in grouped.items():
        settings: dict[str, set[str]] = defaultdict(set)
        for d in runs:
            settings[d["optimizer"]["name"]].add(_params_text(d))
        panels[key] = defaultdict(list)
        for d in runs:
            label = d["optimizer"]["name"]
            if len(settings[label]) > 1:  # the same optimizer with several settings: say which
                label += " " + _params_text(d)
            panels[key][label].append(d)
    return panels


def preset_of(document: dict) -> str | None:
    preset = document.get("preset")
    return str(preset) if preset else None


def control_groups(documents: list[dict]) -> dict[tuple[str, str, str], list[dict]]:
    """Control runs by plant, learner and settings (its parameters and preset; a summary row's
    label where its parameters are unknown), as control_table and the figures take them."""
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for d in documents:
        params = d["learner"].get("params")
        text = (f"label={d.get('label')}" if params is None
                else ",".join(f"{k}={v}" for k, v in sorted(params.items())))
        if preset_of(d):
            text += f";preset={preset_of(d)}"
        groups[(d["plant"]["name"], d["learner"]["name"], text)].append(d)
    return dict(groups)


def learner_settings(groups: dict[tuple[str, str, str], list[dict]]) -> dict[tuple[str, str], list[dict]]:
    """Per plant and learner, the parameters of each of its configurations: what `settings_text`
    compares to say what differs."""
    settings: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for (plant, learner, _params), runs in groups.items():
        settings[(plant, learner)].append(runs[0]["learner"].get("params") or {})
    return dict(settings)


def settings_text(document: dict, others: list[dict], exclude: Sequence[str] = ()) -> str:
    """A configuration's settings cell: the parameters (but `exclude`) whose values differ among
    the learner's configurations, then its preset; a summary row without parameters shows its label."""
    mine = document["learner"].get("params")
    if mine is None:
        label, name = str(document.get("label", "")), document["learner"]["name"]
        parts = [label] if label and label != name else []
    else:
        varying = sorted(k for k in mine if k not in exclude and len({repr(p.get(k)) for p in others}) > 1)
        parts = [", ".join(f"{k}={mine[k]}" for k in varying)] if varying else []
    if preset_of(document):
        parts.append(f"preset={preset_of(document)}")
    return ", ".join(parts) or "-"
