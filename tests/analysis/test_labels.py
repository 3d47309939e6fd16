"""Labels that tell entries apart (`poleharness.analysis.labels`): `distinct` names every key that varies
within a name, `unusual` only the keys where an entry departs from what most of its name share."""

from hypothesis import given
from hypothesis import strategies as st

from poleharness.analysis.labels import distinct, unusual

ON = {"friction": 1.0, "noise": 0.01, "drift": 0.003, "delay": 0.002}


def test_an_ablation_is_named_by_the_one_setting_it_turns_off():
    boards = [dict(ON)] + [{**ON, k: 0.0} for k in ON]
    names = ["rig"] * len(boards)
    assert distinct(names, boards) == [tuple(sorted(ON))] * len(boards)
    assert unusual(names, boards) == [()] + [(k,) for k in sorted(ON, key=list(ON).index)]


def test_a_tie_names_every_varying_key_and_a_unique_name_none():
    params = [{"mu": 0.0, "f": 1}, {"mu": 0.5, "f": 1}, {"x": 2}]
    assert unusual(["barto", "barto", "lqr"], params) == [("mu",), ("mu",), ()]


@given(st.lists(st.dictionaries(st.sampled_from("abc"), st.integers(0, 2), max_size=3), min_size=1, max_size=6))
def test_unusual_keys_are_varying_keys_and_tell_apart_what_distinct_tells_apart(params):
    names = ["p"] * len(params)
    full, shown = distinct(names, params), unusual(names, params)
    for keys, some in zip(full, shown, strict=True):
        assert set(some) <= set(keys)
    seen = {}
    for p, some in zip(params, shown, strict=True):
        label = tuple((k, p.get(k, "<absent>")) for k in some)
        whole = tuple((k, p.get(k, "<absent>")) for k in full[0])
        assert seen.setdefault(label, whole) == whole  # one label, one setting
