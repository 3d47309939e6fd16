"""The cart-pole of appendix B: symmetry, batch/single agreement, bounds, Florian's friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.errors import HarnessError
from poleharness.registry.registration import check
from poleharness.plugins.plants.barto import Barto, Geva, accelerations

finite = st.floats(-3.0, 3.0, allow_nan=False)
states = st.tuples(finite, st.floats(-20, 20), st.floats(-3, 3), st.floats(-20, 20))
forces = st.floats(-20.0, 20.0, allow_nan=False)
frictions = st.sampled_from(["thesis", "florian"])
frictionless = st.booleans()


def plant_for(friction: str, zero: bool) -> Barto:
    return Barto(friction=friction, **({"mu_p": 0.0, "mu_r": 0.0} if zero else {"mu_p": 0.002, "mu_r": 0.5}))


@given(states, forces, frictions, frictionless)
def test_mirror_symmetry(s, u, friction, zero):
    """(s, u) -> (-s, -u) gives exactly -next: the equations are odd in state and force."""
    plant = plant_for(friction, zero)
    s = np.array(s)
    assert np.array_equal(plant.step(-s, -u), -plant.step(s, u))


@given(st.lists(st.tuples(states, forces), min_size=1, max_size=40), frictions, frictionless)
def test_batch_and_single_steps_agree_exactly(rows, friction, zero):
    plant = plant_for(friction, zero)
    batch = np.array([r[0] for r in rows])
    u = np.array([r[1] for r in rows])
    single = np.array([plant.step(batch[i], u[i]) for i in range(len(rows))])
    assert np.array_equal(plant.step(batch, u), single)


@given(states)
def test_collapse_is_leaving_table_b2_bounds(s):
    """Barto bounds: |theta| < 12 degrees and |x| < 2.4 m, open intervals; velocities free."""
    plant = Barto()
    inside = abs(s[0]) < math.radians(12) and abs(s[2]) < 2.4
    assert plant.failed(np.array(s)) is (not inside)


@given(st.lists(states, min_size=1, max_size=30))
def test_batch_collapse_check_agrees_with_single(rows):
    plant = Barto()
    batch = np.array(rows)
    assert plant.failed(batch).tolist() == [plant.failed(r) for r in batch]


def test_geva_bounds_are_90_degrees_and_nan_is_a_collapse():
    assert not Geva().failed(np.array([math.radians(89), 0, 0, 0]))
    assert Geva().failed(np.array([math.radians(90), 0, 0, 0]))
    assert Barto().failed(np.array([0.0, math.nan, 0.0, 0.0]))
    assert Barto().failed(np.array([0.0, 0.0, -2.4, 0.0]))


def test_parameters_follow_table_b3_with_the_documented_corrections():
    barto = Barto()
    assert dict(barto.params) == {
        "g": 9.81, "M": 1.0, "m": 0.1, "l": 0.5, "I": None, "mu_p": 2e-6, "mu_r": 5e-4,
        "dt": 0.02, "friction": "thesis",
    }
    assert barto.inertia == pytest.approx(0.1 * 0.25 / 3)
    assert Barto(I=0.0).inertia == 0.0
    assert Geva().params["mu_r"] == 0.0 and Geva().params["mu_p"] == 0.0


def test_upright_equilibrium_and_gravity_direction():
    plant = Barto(mu_p=0.0, mu_r=0.0)
    assert np.array_equal(plant.step(np.zeros(4), 0.0), np.zeros(4))
    # theta > 0 leans towards -x (figure B.1): gravity makes it fall further.
    nxt = plant.step(np.array([0.1, 0.0, 0.0, 0.0]), 0.0)
    assert nxt[1] > 0
    # a positive force accelerates the trolley to +x and raises theta_ddot (eq B.23).
    nxt = plant.step(np.zeros(4), 10.0)
    assert nxt[3] > 0 and nxt[1] > 0


def test_euler_step_matches_eqs_b23_b24_by_hand():
    """One step computed directly from the printed equations (mu_p in the torque balance)."""
    g, M, m, l, mu_p, mu_r, dt = 9.81, 1.0, 0.1, 0.5, 2e-6, 5e-4, 0.02
    inertia = m * l * l / 3
    th, thd, x, xd, u = 0.05, -0.3, 0.2, 0.7, 7.0
    sgn = 1.0
    num = -mu_p * thd / (m * l) + g * math.sin(th) + math.cos(th) / (M + m) * (
        u - mu_r * sgn - m * l * thd**2 * math.sin(th)
    )
    th_acc = num / (l * (inertia / (m * l * l) + 1 - math.cos(th) ** 2 * m / (M + m)))
    x_acc = (u - mu_r * sgn + m * l * (th_acc * math.cos(th) - thd**2 * math.sin(th))) / (M + m)
    expected = [th + dt * thd, thd + dt * th_acc, x + dt * xd, xd + dt * x_acc]
    assert Barto().step(np.array([th, thd, x, xd]), u) == pytest.approx(expected, rel=1e-14, abs=1e-15)


@settings(max_examples=300)
@given(states, forces)
def test_florian_friction_satisfies_newton_euler_with_coulomb_friction(s, u):
    """The corrected model's accelerations solve the force and torque balances (eqs B.2–B.4)
    with trolley friction mu_c |N| sign(x_dot) on the true normal force N."""
    plant = Barto(friction="florian", mu_r=0.8, mu_p=0.01)
    g, M, m, l, inertia, mu_p, mu_r = plant.p[:7]
    th, thd, _x, xd = s
    th_acc, x_acc = accelerations(th, thd, xd, u, plant.p)
    mu_c = mu_r / ((M + m) * g)
    normal = (M + m) * g - m * l * (th_acc * math.sin(th) + thd**2 * math.cos(th))
    friction = mu_c * abs(normal) * np.sign(xd)
    torque = (inertia + m * l * l) * th_acc - (m * g * l * math.sin(th) + m * l * math.cos(th) * x_acc - mu_p * thd)
    force = (M + m) * x_acc - (u + m * l * (th_acc * math.cos(th) - thd**2 * math.sin(th)) - friction)
    scale = 1.0 + abs(u) + m * l * thd**2 + (M + m) * g
    assert abs(torque) < 1e-9 * scale
    assert abs(force) < 1e-9 * scale


@given(states, forces)
def test_florian_and_thesis_models_agree_without_friction(s, u):
    s = np.array(s)
    assert np.allclose(plant_for("florian", True).step(s, u), plant_for("thesis", True).step(s, u), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"mass": "1"}, "unknown parameter of plant 'barto' 'mass'"),
        ({"M": "heavy"}, "bad value 'heavy' for parameter 'M' of plant 'barto': expected a number"),
        ({"M": "0"}, "must be > 0"),
        ({"mu_r": "-1"}, "must be >= 0"),
        ({"dt": "nan"}, "must be finite"),
        ({"friction": "sticky"}, "must be one of thesis, florian"),
    ],
)
def test_bad_plant_parameters_are_rejected(overrides, message):
    with pytest.raises(HarnessError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Barto(**overrides)


def test_unknown_parameter_suggests_close_match():
    with pytest.raises(HarnessError, match=r"did you mean 'mu_r'"):
        Barto(mu_rr="0")


# --- Plants of every shape (issue 8 item 4): live-only, plain-Python step_one, default starts ---

from poleharness.budget import Budget  # noqa: E402
from poleharness.plant import Plant, Start  # noqa: E402
from poleharness.results import validate  # noqa: E402
from poleharness.engine.run import RunSpec, execute  # noqa: E402
from plant_shapes import LiveBarto, PyBarto, py_step, shapes_registry  # noqa: E402


@pytest.fixture(scope="module")
def reg():
    return shapes_registry()


def shape_run(reg, plant, learner, on_note=None, **kw):
    budget = kw.pop("budget", Budget(max_trials=4, max_steps=300))
    return execute(RunSpec(plant, learner, budget, **kw), reg, ["test"], on_note=on_note)


def test_default_start_is_the_first_start_unless_set():
    class Two(Plant):
        starts = {"b": Start("b", "one"), "a": Start("a", "two")}

    class Chosen(Two):
        default_start = "a"

    class Other(Chosen):
        """Inherits a default start it no longer has: an error at registration, never replaced silently."""
        name, description, starts = "other", "a plant whose starts replace its parent's", {"c": Start("c", "three")}

    assert (Barto.default_start, Two.default_start, Chosen.default_start, Other.default_start) == ("barto", "b", "a", "a")
    assert LiveBarto.default_start == "upright"
    problems = check("plants", "plant", Other).problems
    assert "has no default start: default_start 'a' is not one of its starts (c)" in problems


def test_a_plain_python_step_one_steps_as_the_compiled_one_and_is_not_compiled():
    assert Barto().compiled and not PyBarto().compiled and not hasattr(LiveBarto, "step_one")
    rng = np.random.default_rng(0)
    states, forces = rng.uniform(-0.5, 0.5, (9, 4)), rng.uniform(-10, 10, 9)
    assert np.array_equal(PyBarto().step(states, forces), Barto().step(states, forces))  # no step_rows: row by row
    assert np.array_equal(PyBarto().step(states[0], forces[0]), Barto().step(states[0], forces[0]))
    live = LiveBarto()
    assert live.failed(np.array([math.radians(12), 0, 0, 0])) and not live.failed(np.zeros(4))
    assert py_step((0.1, 0.2, 0.3, 0.4), 5.0, live.p) == Barto.step_one((0.1, 0.2, 0.3, 0.4), 5.0, Barto().p)


def key(doc):
    return [(t["steps"], t["ended"], t["flops"], t["start_state"], t.get("policy")) for t in doc["trials"]]


@pytest.mark.parametrize("learner, params, budget", [
    ("ase-ace", {}, Budget(max_trials=6, max_steps=300)),
    ("linear", {"k_theta": -12.0}, Budget(max_trials=2, max_steps=300)),
    ("linear", {}, Budget(max_trials=2, max_steps=300, max_flops=1500)),
    ("cma-es", {}, Budget(max_trials=10, max_steps=300)),
    ("cma-es", {"regulator": "mlp", "hidden": 2, "sigma0": 1.0}, Budget(max_trials=6, max_steps=300)),
])
@pytest.mark.parametrize("plant", ["live-barto", "py-barto"])
def test_live_and_plain_python_plants_run_every_learner_with_the_compiled_plants_trials(reg, plant, learner, params, budget):
    """Same physics, same arithmetic: exactly the trials of the compiled `barto` from the same
    start (a learner's default start falls back to the live plant's own, `upright` = `barto`)."""
    shape = shape_run(reg, plant, learner, learner_params=params, budget=budget, seed=4)
    compiled = shape_run(reg, "barto", learner, learner_params=params, budget=budget, seed=4,
                         start="barto" if plant == "live-barto" else None)
    validate(shape)
    assert shape["start"]["name"] == ("upright" if plant == "live-barto" else compiled["start"]["name"])
    assert key(shape) == key(compiled) and shape["stop_reason"] == compiled["stop_reason"]
    assert len({t["steps"] for t in shape["trials"]}) > 1 or learner == "linear"  # trials that differ


def test_an_unusable_kernel_is_noted_once_per_run_and_a_live_plant_needs_no_note(reg):
    notes = []
    shape_run(reg, "py-barto", "ase-ace", on_note=notes.append)
    shape_run(reg, "live-barto", "cma-es", on_note=notes.append)
    shape_run(reg, "barto", "ase-ace", on_note=notes.append)
    assert notes == ["note: plant 'py-barto' has a plain-Python step_one (not numba-compiled): "
                     "every trial runs step by step, which is slow"]


def test_the_cli_runs_a_plain_python_plant_with_one_note(cli, tmp_path, monkeypatch):
    """Through the CLI, the note appears once for the whole command (here with an installed
    plugin providing the plant)."""
    from plugin_factory import install_fake_plugin

    source = '''
        from poleharness import hookimpl
        from poleharness.plugins.plants.barto import Barto, cartpole_step

        class Slow(Barto):
            name = "slow-barto"
            description = "barto with a plain-Python step_one"
            step_one = staticmethod(cartpole_step.py_func)

        @hookimpl
        def register_plants(register):
            register(Slow)
    '''
    install_fake_plugin(tmp_path / "site", "slow-dist", "1.0", {"slow": "slow_plant"}, {"slow_plant": source})
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    r = cli("run", "--plant", "slow-barto", "--learner", "linear", "--runs", "2", "--max-steps", "200",
            "--out", str(tmp_path / "out"))
    assert r.code == 0, r.err
    assert r.err.splitlines() == ["note: plant 'slow-barto' has a plain-Python step_one (not numba-compiled): "
                                  "every trial runs step by step, which is slow"]


def test_an_aborted_trial_is_recorded_not_learned_from_and_the_run_goes_on(reg):
    """The live session raises TrialAborted at step 5 of trial 2: that trial is `aborted` with the
    session's reason, its failed step is not learned from, and the following trials run."""
    from plant_shapes import add
    from poleharness.plugins.learners.ase_ace import AseAce

    class Counting(AseAce):
        name = "ase-ace-counting"
        learned = 0

        def learn(self, reward, next_state, failed):
            Counting.learned += 1
            super().learn(reward, next_state, failed)

    add(reg, "learners", Counting)
    closed = LiveBarto.closed
    doc = shape_run(reg, "live-barto", "ase-ace-counting", plant_params={"abort_trial": 2, "abort_step": 5})
    validate(doc)
    assert [t["ended"] for t in doc["trials"]] == ["collapse", "aborted", "collapse", "collapse"]
    assert doc["trials"][1]["steps"] == 4 and doc["trials"][1]["aborted_reason"] == "link: reply missed its 20 ms deadline"
    assert "aborted_reason" not in doc["trials"][0]
    assert Counting.learned == doc["metrics"]["total_steps"]  # one learn per completed step
    assert LiveBarto.closed == closed + 1  # one session per run, closed at its end


def test_an_aborted_policy_trial_is_not_told_and_its_regulator_is_tried_again(reg):
    doc = shape_run(reg, "live-barto", "cma-es", plant_params={"abort_trial": 2, "abort_step": 3},
                    budget=Budget(max_trials=4, max_steps=300))
    ended = [t["ended"] for t in doc["trials"]]
    assert ended[1] == "aborted" and "aborted" not in ended[2:]
    assert doc["trials"][1]["policy"] == doc["trials"][2]["policy"]
    assert doc["trials"][2]["policy"] != doc["trials"][3]["policy"]
