"""BPTT through a frozen network model (section 4.1.4): the gradient of the rollout error with
respect to the controller's weights equals a finite-difference derivative (relative error < 1e-5
over random weights)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.nn.network import Network
from poleharness.plugins.learners.bptt import rollout_gradient

CONTROLLER, MODEL = Network(4, 5, 1), Network(5, 6, 4)


@settings(max_examples=15)
@given(st.integers(0, 2**32), st.sampled_from(["per_step", "final"]), st.integers(1, 25))
def test_the_bptt_gradient_equals_a_finite_difference_derivative(seed, kind, horizon):
    rng = np.random.default_rng(seed)
    wc = rng.normal(0, 0.5, CONTROLLER.n_weights)
    wm = rng.normal(0, 0.3, MODEL.n_weights)
    x0, q, target = rng.normal(0, 0.2, 4), rng.uniform(0.5, 2.0, 4), rng.normal(0, 0.1, 4)
    error, grad = rollout_gradient(CONTROLLER, wc, MODEL, wm, x0, horizon, q, target, kind)
    h = 1e-6
    fd = np.array([(rollout_gradient(CONTROLLER, wc + h * e, MODEL, wm, x0, horizon, q, target, kind)[0]
                    - rollout_gradient(CONTROLLER, wc - h * e, MODEL, wm, x0, horizon, q, target, kind)[0]) / (2 * h)
                   for e in np.eye(wc.size)])
    scale = max(np.linalg.norm(fd), 1e-8)
    assert np.linalg.norm(grad - fd) / scale < 1e-5
    assert error >= 0.0


def test_the_per_step_error_counts_every_step_and_the_final_only_the_last():
    wc, wm = np.zeros(CONTROLLER.n_weights), np.zeros(MODEL.n_weights)  # u = 0, the model predicts no change
    x0, q, target = np.array([0.1, 0.0, 0.0, 0.0]), np.ones(4), np.zeros(4)
    per_step = rollout_gradient(CONTROLLER, wc, MODEL, wm, x0, 10, q, target, "per_step")[0]
    final = rollout_gradient(CONTROLLER, wc, MODEL, wm, x0, 10, q, target, "final")[0]
    assert per_step == pytest.approx(10 * 0.1 ** 2, rel=1e-14)
    assert final == pytest.approx(0.1 ** 2, rel=1e-14)


# --- the learner's own objectives (RolloutObjective: squashed actions, the lorry's whole trials) ---

from poleharness.budget import Budget, FlopCounter  # noqa: E402
from poleharness.engine.run import execute  # noqa: E402
from poleharness.engine.setup import RunSpec  # noqa: E402
from poleharness.errors import HarnessError  # noqa: E402
from poleharness.plugins.learners.bptt import (  # noqa: E402
    BPTT,
    RolloutCost,
    RolloutObjective,
    fold_model,
    objective_weights,
    rollout,
    rollout_error,
)
from poleharness.plugins.plants.barto import Barto  # noqa: E402
from poleharness.plugins.plants.lorry import Lorry  # noqa: E402
from poleharness.results import validate  # noqa: E402

SMALL = dict(model_transitions=300, model_hidden=4, hidden=3, model_iterations=20, controller_iterations=3,
             rollouts=3, max_rollout=60, horizon=20)


def _objective(registry, plant, seed: int) -> tuple[RolloutObjective, np.ndarray]:
    """The objective the learner minimises on `plant`, with a random model and random starts in
    standardised coordinates about a plausible centre and scale, and random controller weights."""
    rng = np.random.default_rng(seed)
    learner = BPTT(plant, rng, FlopCounter(), registry, **SMALL)
    controller, model = learner.controller, learner.model
    if plant.has_goal:  # the lorry: a centre mid-yard, steps of the order of a step's change
        c, s = np.array([60.0, 0.0, 0.0, 0.0]), np.array([40.0, 30.0, 0.6, 0.3])
        wm = fold_model(model, rng.normal(0, 0.3, model.n_weights), s, np.array([-0.2, 0.0, 0.0, 0.0]),
                        np.array([0.05, 0.05, 0.01, 0.02]))
        starts = (np.column_stack([rng.uniform(2, 20, 3), rng.uniform(-10, 10, 3), rng.uniform(-0.5, 0.5, 3),
                                   rng.uniform(-0.3, 0.3, 3)]) - c) / s
        ended, horizon = learner._ended(c, s), 100
    else:
        c, s = np.zeros(4), np.array(SCALES_CP)
        wm = rng.normal(0, 0.3, model.n_weights)
        starts, ended, horizon = rng.normal(0, 0.3, (3, 4)), None, 30
    objective = RolloutObjective(controller, model, wm, starts, horizon, learner.q * s**2, (learner.target - c) / s,
                                 learner.kind, ended, FlopCounter())
    return objective, rng.normal(0, 0.5, controller.n_weights)


SCALES_CP = (0.2, 2.0, 2.4, 1.5)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**32), st.sampled_from(["lorry", "barto"]))
def test_the_learners_gradient_equals_a_finite_difference_derivative_of_its_error(registry, seed, plant):
    """Both objectives as the learner builds them (the lorry's final error over whole trials that
    end at the model's collapse or goal, the cart-pole's per-step error over a fixed horizon),
    actions squashed: BPTT's gradient against central differences, relative error < 1e-5."""
    objective, w = _objective(registry, Lorry() if plant == "lorry" else Barto(), seed)
    g = objective.grad(w)
    h = 1e-6
    fd = np.array([(objective.f(w + h * e) - objective.f(w - h * e)) / (2 * h) for e in np.eye(w.size)])
    assert np.linalg.norm(g - fd) / max(np.linalg.norm(fd), 1e-8) < 1e-5


def test_whole_trials_end_at_the_models_collapse_or_goal_and_the_final_error_is_the_last_states(registry):
    objective, w = _objective(registry, Lorry(), 3)
    r = rollout(objective.net, w, objective.model, objective.wm, objective.x, objective.horizon, True, objective.ended)
    lengths = np.sum(r.running, axis=0)
    for i, steps in enumerate(lengths.astype(int)):  # a row stops at its first ended state, frozen after
        assert all(not objective.ended(r.zs[t][i:i + 1])[0] for t in range(steps))
        assert steps == objective.horizon or objective.ended(r.zs[steps][i:i + 1])[0]
        assert np.array_equal(r.zs[steps][i], r.zs[-1][i])
    final = ((r.zs[-1] - objective.target) ** 2) @ objective.q
    assert np.allclose(rollout_error(r, objective.q, objective.target, "final"), final, rtol=1e-14)


def test_the_objective_charges_the_steps_each_rollout_runs(registry):
    objective, w = _objective(registry, Lorry(), 5)
    r = rollout(objective.net, w, objective.model, objective.wm, objective.x, objective.horizon, True, objective.ended)
    steps = int(np.sum(r.running))
    cost = RolloutCost.of(objective.net, objective.model, True)
    objective.f(w)
    p = objective.patterns
    assert objective.flops.spent == steps * cost.forward + p * (cost.cost + 1)
    objective.grad(w)
    assert objective.flops.spent == steps * (cost.forward + cost.backward) + p * (2 * cost.cost + 1)


@settings(max_examples=10)
@given(st.integers(0, 2**32))
def test_folding_the_standardisation_into_the_model_is_exact(seed):
    """M fitted to (Delta x - m) / sd on standardised inputs gives Delta z = (sd M + m) / scale."""
    rng = np.random.default_rng(seed)
    net = Network(5, 4, 4)
    w = rng.normal(0, 0.5, net.n_weights)
    scale, m, sd = rng.uniform(0.1, 50, 4), rng.normal(0, 1, 4), rng.uniform(0.01, 2, 4)
    v = rng.normal(0, 1, (6, 5))
    folded = net.forward(fold_model(net, w, scale, m, sd), v).o
    assert np.allclose(folded, (sd * net.forward(w, v).o + m) / scale, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("plant,kind", [("lorry", "final"), ("barto", "per_step")])
def test_a_run_explores_then_runs_the_trained_controller(registry, plant, kind):
    """Random-action trials until model_transitions are recorded (no policy), then the trained
    controller on every later trial (its weights recorded); the plant's kind chooses the error."""
    doc = execute(RunSpec(plant=plant, learner="bptt", budget=Budget(40, 400), seed=1, stop_on_success=False,
                          learner_params=SMALL), registry, ["poleharness", "test"])
    validate(doc)
    trials = doc["trials"]
    explored = [t for t in trials if "policy" not in t]
    assert 0 < len(explored) < len(trials) and all("policy" not in t for t in trials[:len(explored)])
    assert sum(t["steps"] for t in explored) >= 300 > sum(t["steps"] for t in explored[:-1])
    assert all(len(t["policy"]) == Network(4, 3, 1).n_weights for t in trials[len(explored):])
    learner = BPTT(Lorry() if plant == "lorry" else Barto(), np.random.default_rng(0), FlopCounter(), registry)
    assert learner.kind == kind


def test_bad_settings_are_one_line_errors(registry, cli):
    result = cli("run", "--plant", "lorry", "--learner", "bptt", "--param", "controller_optimizer=nope")
    assert result.code == 2 and "controller_optimizer" in result.err and "Traceback" not in result.err
    with pytest.raises(HarnessError, match=r"knows the errors of the lorry .* plant 'other' has \('a', 'b'\)"):
        objective_weights(SimpleNamespace(name="other", state_names=("a", "b")))


@settings(max_examples=10)
@given(st.integers(0, 2**32), st.integers(1, 6))
def test_lesson_k_of_l_moves_the_starts_the_fraction_k_over_l_of_the_way_from_the_dock(registry, seed, lessons):
    """Nguyen and Widrow's lessons, near the dock first: lesson k's starts are target + (k / L)
    (x - target) for one set of recorded states x, the last lesson x itself."""
    rng = np.random.default_rng(seed)
    learner = BPTT(Lorry(), rng, FlopCounter(), registry, lessons=lessons, rollouts=4)
    recorded = rng.uniform(-50, 150, (30, 4))
    starts = learner._lessons(recorded)
    assert len(starts) == lessons
    last = starts[-1]
    assert all(any(np.array_equal(row, r) for r in recorded) for row in last)
    for k, lesson in enumerate(starts, 1):
        assert np.allclose(lesson, learner.target + (k / lessons) * (last - learner.target), rtol=1e-12, atol=1e-12)


def test_the_lorrys_model_ignores_its_position_and_the_cart_poles_nothing(registry):
    """model_ignores=auto: the fitted lorry model's prediction does not change with x and y
    (their input weights are zero); the cart-pole's model sees its whole state."""
    learner = BPTT(Lorry(), np.random.default_rng(2), FlopCounter(), registry, **SMALL)
    rng = np.random.default_rng(3)
    for _ in range(SMALL["model_transitions"]):
        x = np.array([rng.uniform(50, 150), rng.uniform(-50, 50), rng.uniform(-1, 1), rng.uniform(-1, 1)])
        learner.transitions.append((x, float(rng.uniform(-1, 1)), learner.plant.step(x, 0.5)))
    learner._fit_model()
    W1 = learner.model.unpack(learner.wm)[0]
    assert np.all(W1[:, :2] == 0.0) and np.all(W1[:, 2:4] != 0.0)
    assert learner._ignored().tolist() == [0, 1]
    assert BPTT(Barto(), np.random.default_rng(0), FlopCounter(), registry)._ignored().size == 0
    with pytest.raises(HarnessError, match=r"'model_ignores' of learner 'bptt': 'z' is not a state of plant 'lorry'"):
        BPTT(Lorry(), np.random.default_rng(0), FlopCounter(), registry, model_ignores="x,z")._ignored()


@settings(max_examples=20)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-1, 1), st.floats(-1, 1)), min_size=1,
                max_size=8))
def test_the_lorrys_batch_goal_test_is_its_goal_test_row_by_row(rows):
    from poleharness.plugins.plants.lorry import at_dock_rows

    plant = Lorry()
    states = np.array(rows, dtype=np.float64)
    assert at_dock_rows(states, plant.p).tolist() == [plant.at_goal(s) for s in states]
