"""The `lqr` plant (section 4.2): the barto linearisation, the cost of eq 4.11, bad matrices,
task-file matrices, and its compiled trials agreeing with the step-by-step path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from poleharness.bench import suite
from poleharness.budget import Budget
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.errors import HarnessError
from poleharness.plugins.plants.barto import Barto
from poleharness.plugins.plants.lqr import Lqr, barto_linearisation, discounted_lqr_gain, stabilisable
from poleharness.results import validate

from helpers.registries import added

CMD = ["poleharness", "test"]


def test_the_default_matrices_are_a_finite_difference_jacobian_of_bartos_step_at_upright():
    barto = Barto(mu_p=0.0, mu_r=0.0)
    A, B = barto_linearisation(0.02)
    h = 1e-6
    J = np.column_stack([(barto.step(h * e, 0.0) - barto.step(-h * e, 0.0)) / (2 * h) for e in np.eye(4)])
    Ju = (barto.step(np.zeros(4), h) - barto.step(np.zeros(4), -h)) / (2 * h)
    assert np.abs(J - A).max() / np.abs(A).max() < 1e-6
    assert np.abs(Ju - B[:, 0]).max() / np.abs(B).max() < 1e-6
    plant = Lqr()
    assert np.array_equal(plant.A, A) and np.array_equal(plant.B, B)
    assert np.array_equal(plant.E, np.eye(4)) and np.array_equal(plant.F, np.eye(1)) and plant.gamma == 0.95


@settings(max_examples=30)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4), st.floats(-5, 5))
def test_the_step_is_a_x_plus_b_u_and_the_reward_minus_eq_4_11(x, u):
    plant = Lqr()
    x = np.array(x)
    following = plant.step(x, u)
    assert np.allclose(following, plant.A @ x + plant.B[:, 0] * u, rtol=1e-14, atol=1e-15)
    assert plant.reward(x, u, following, False) == pytest.approx(-(x @ x + u * u), rel=1e-13)
    assert plant.rewards and not plant.has_goal


def test_table_b4_stabilises_the_default_plant_and_u_star_is_the_dare_gain():
    plant = Lqr()
    U0 = np.array([[-19.0, -7.0, 1.0, 2.0]])
    assert np.abs(np.linalg.eigvals(plant.A + plant.B @ U0)).max() < 1
    U = plant.optimal_gain()
    # U* satisfies the discounted Bellman equation's policy condition: U = -(F + g B'PB)^-1 g B'PA
    assert U.shape == (1, 4) and np.abs(np.linalg.eigvals(plant.A + plant.B @ U)).max() < 1
    assert np.allclose(U, [[-15.4890971, -3.99712483, 0.03308663, 0.14952251]], rtol=1e-6)


BAD = [
    ({"A": [[1.0, 0.0], [0.0, 1.0]]}, "a 2 x 2 A needs its own B (2 x 1)"),
    ({"A": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "B": [[0.0], [1.0]]}, "A must be square (n x n), got 2 x 3"),
    ({"A": [[1.0, 0.0], [0.0]], "B": [0.0, 1.0]}, "its rows differ in length"),
    ({"A": [[1.0, 0.1], [0.0, 1.0]], "B": [[0.0, 1.0], [1.0, 0.0]]}, "B must be 2 x 1"),
    ({"E": [[1.0, 0.0], [0.0, 1.0]]}, "E must be 4 x 4, got 2 x 2"),
    ({"E": [[1.0, 0.5, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]},
     "E must be symmetric positive definite"),
    ({"E": [[1.0, 0, 0, 0], [0, 0.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]}, "E must be symmetric positive definite"),
    ({"F": -1.0}, "F must be symmetric positive definite"),
    ({"F": [[1.0, 0.0]]}, "F must be 1 x 1, got 1 x 2"),
    ({"A": [[1.1, 0.0], [0.0, 0.5]], "B": [[0.0], [1.0]]}, "(A, B) is not stabilisable"),
    ({"A": [[float("nan"), 0.0], [0.0, 0.5]], "B": [[0.0], [1.0]]}, "every entry must be finite"),
    ({"B": [["x"], [1.0], [0.0], [0.0]]}, "expected a matrix"),
    ({"A": "[[1]]"}, "is a matrix: give it in a task file"),
]


@pytest.mark.parametrize("params, message", BAD)
def test_bad_matrices_are_one_line_errors(params, message):
    with pytest.raises(HarnessError, match=None) as info:
        Lqr(**params)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_bad_matrices_from_the_command_line_exit_2_with_one_line(cli):
    result = cli("run", "--plant", "lqr", "--learner", "linear", "--plant-param", "A=1")
    assert result.code == 2 and "is a matrix: give it in a task file" in result.err


def test_stabilisable_is_the_pbh_test():
    assert stabilisable(np.array([[1.1, 0.0], [0.0, 0.5]]), np.array([[1.0], [0.0]]))
    assert not stabilisable(np.array([[1.1, 0.0], [0.0, 0.5]]), np.array([[0.0], [1.0]]))
    assert stabilisable(np.array([[0.5, 0.0], [0.0, 0.5]]), np.array([[0.0], [0.0]]))  # stable already


def test_a_task_file_gives_the_matrices_and_the_runs_use_them(tmp_path, registry):
    path = tmp_path / "two.toml"
    path.write_text('kind = "control"\nplant = "lqr"\nlearner = "random-search"\nseeds = 1\nmax_trials = 3\n'
                    'max_steps = 50\n[plant_params]\nA = [[1.0, 0.1], [0.0, 1.0]]\nB = [[0.0], [0.1]]\nF = 0.5\n'
                    'gamma = 0.9\n')
    (job,) = suite.load(path)
    assert job.spec.plant_params["A"] == [[1.0, 0.1], [0.0, 1.0]]
    doc = execute(job.spec, registry, CMD)
    validate(doc)
    assert doc["plant"]["params"]["B"] == [[0.0], [0.1]] and doc["plant"]["params"]["F"] == [[0.5]]
    assert len(doc["trials"][0]["start_state"]) == 2 and "return" in doc["trials"][0]
    path.write_text('kind = "control"\nplant = "lqr"\nlearner = "linear"\n[plant_params]\nA = [[1.0, "a"]]\n')
    with pytest.raises(HarnessError, match="plant_params.A.*a list of lists of numbers"):
        suite.load(path)


def test_a_diverging_policy_is_a_collapse_at_the_bound(registry):
    doc = execute(RunSpec(plant="lqr", learner="linear", budget=Budget(3, 10_000), learner_params={"k_theta": 0.0}),
                  registry, CMD)
    assert [t["ended"] for t in doc["trials"]] == ["collapse"] * 3
    assert doc["metrics"]["trials_to_success"] is None


def test_table_b4_regulates_the_default_plant_and_reaches_a_goal(registry):
    doc = execute(RunSpec(plant="lqr", learner="linear", budget=Budget(2, 2000)), registry, CMD)
    assert doc["trials"][0]["ended"] == "max_steps" and doc["trials"][0]["return"] < 0
    goal = execute(RunSpec(plant="lqr", learner="linear", budget=Budget(2, 2000), plant_params={"goal_radius": 0.01}),
                   registry, CMD)
    trial = goal["trials"][0]
    assert trial["ended"] == "goal" and 0 < trial["steps"] < 2000 and goal["stop_reason"] == "success"


def _python_step(s, u, p):
    return Lqr.step_one(s, u, p)  # a plain-Python step_one: compiled trials cannot call it


class SlowLqr(Lqr):
    name = "slow-lqr"
    step_one = _python_step


@settings(max_examples=5)
@given(st.integers(0, 2**32))
def test_compiled_policy_trials_on_lqr_equal_step_by_step(registry, seed):
    spec = dict(learner="random-search", budget=Budget(max_trials=10, max_steps=300), seed=seed, stop_on_success=False,
                plant_params={"goal_radius": 0.02})
    with added(registry, ("plants", SlowLqr)):
        fast = execute(RunSpec(plant="lqr", **spec), registry, CMD)
        slow = execute(RunSpec(plant="slow-lqr", **spec), registry, CMD)
    assert slow["stop_reason"] == "max_trials" and "error" not in slow
    def key(d):
        return [(t["steps"], t["ended"], t["flops"], t["return"]) for t in d["trials"]]
    assert key(fast) == key(slow)


def test_discounted_gain_equals_policy_iteration_on_the_known_model():
    plant = Lqr()
    A, B, E, F, g = plant.A, plant.B, plant.E, plant.F, plant.gamma
    U = np.array([[-19.0, -7.0, 1.0, 2.0]])
    for _ in range(30):  # Hewer's policy iteration with the exact model
        Acl = np.sqrt(g) * (A + B @ U)
        P = __import__("scipy").linalg.solve_discrete_lyapunov(Acl.T, E + U.T @ F @ U)
        U = -np.linalg.solve(F + g * B.T @ P @ B, g * B.T @ P @ A)
    assert np.allclose(U, discounted_lqr_gain(A, B, E, F, g), rtol=1e-9)
