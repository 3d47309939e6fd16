"""Fuzzing the command line: every subcommand, and generated task files.

Each case runs `poleharness.cli.app.main` in process, in a fresh working directory under a temporary
HOME, with tiny budgets forced (every valid run is short), under a time limit. For every case:
exit 0 with its files written, or exit 2 with exactly one line on stderr — never an uncaught
exception (a traceback), never exit 1 (built-in entries only), never a hang, never a file outside
the `--out` given (or the user cache folder), and no `--out` left behind by a command that failed.

The default run is a few hundred cases (derandomized: the same every time); with
`POLEHARNESS_FUZZ_EXAMPLES=5000` it runs that many random cases and collects every failure instead
of stopping at the first, printing the counts (and, with `POLEHARNESS_FUZZ_REPORT=FILE`, writing
them as JSON).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
import traceback
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from poleharness.cli.app import main

EXAMPLES = int(os.environ.get("POLEHARNESS_FUZZ_EXAMPLES", "300"))
LONG = "POLEHARNESS_FUZZ_EXAMPLES" in os.environ
#: A file to append every case to (argv, exit code, stderr), for reading what the fuzzer did.
LOG = os.environ.get("POLEHARNESS_FUZZ_LOG")
#: Seconds one case may take; the budgets below keep a valid case far shorter.
TIME_LIMIT_S = int(os.environ.get("POLEHARNESS_FUZZ_TIME_LIMIT_S", "30"))


class Hang(BaseException):
    """Raised by the alarm when a case overruns its time limit (not an Exception: main() must not
    be able to swallow it)."""


# ---- value pools: valid (all small) and invalid values, as typed on a command line ----
INTS_SMALL = ["1", "2", "3"]
INTS_BAD = ["0", "-1", "2.5", "abc", "", "1e3", "nan", "99999999999999999999999"]
FLOATS_BAD = ["0", "-1", "abc", "", "inf", "-inf", "nan", "1e309"]
SEEDS = ["0", "1", "7", "-1", "abc", "2.5", "18446744073709551617"]
LEARNERS = ["linear", "ase-ace", "q-boxes", "watkins-q", "random-boxes", "random-search", "simplex", "powell",
            "cma-es", "predictor", "linaer", ""]
PLANTS = ["barto", "geva", "bart", ""]
TASKS = ["sin", "abs", "xor", "10encoder", "simpole", "classify", "munro", "errorbars", "sine"]
OPTIMIZERS = ["gd", "gdmom", "gdmomB", "deltabardelta", "rprop", "qp", "hscgrbp", "scg", "scgrbp", "bfgslnsrch",
              "bfgslinmin", "dfplnsrch", "dfplinmin", "scipy-bfgs", "scipy-cg", "scipy-lbfgsb", "scgg", ""]
STARTS = ["barto", "perturbed-barto", "geva", "random", "upright", ""]
LEARNER_PARAMS = ["k_theta", "k_x", "bang", "b", "decoder", "delta", "alpha", "beta", "epsilon", "noise", "scale",
                  "regulator", "hidden", "block", "popsize", "train_optimizer", "search_optimizer", "predictor_hidden",
                  "ei_samples", "max_points", "initial_sd", "nope", "1x", ""]
PLANT_PARAMS = ["g", "M", "m", "l", "I", "mu_p", "mu_r", "dt", "friction", "mass", ""]
TASK_PARAMS = ["patterns", "per_class", "points", "noise", "gap", "alpha", "reach", "model_hidden", "model_seed",
               "data_seed", "theta_max_deg", "force_max", "nope"]
OPT_PARAMS = ["alpha", "beta", "mu", "eta", "sigma", "lambda", "nope"]
VALUES = ["0", "1", "-1", "0.5", "2.7", "-19", "1e-300", "1e308", "1e9", "inf", "nan", "abc", "", "true", "no",
          "none", "florian", "thesis", "barto162", "mlp", "linear", "3", "5", "50", "1000", "1000000", "1" + "0" * 400]
ACTIVATIONS = ["tanh", "logsig", "relu", ""]
CONNECTIVITIES = ["layered", "full", "dense"]
RUN_OUTS = ["out", "o/deep", ".", "blocker/sub", "existing"]
FILE_OUTS = ["t.csv", "sub/t.csv", "existing", ".", "blocker/t.csv", "existing/t.csv"]


def pick(values: list[str]) -> st.SearchStrategy[str]:
    return st.sampled_from(values)


def mostly(valid: st.SearchStrategy, bad: st.SearchStrategy) -> st.SearchStrategy:
    """A valid value most of the time (hypothesis favours small integers: the bad value is the
    largest choice), so that whole commands and files are often valid."""
    return st.integers(0, 4).flatmap(lambda i: bad if i == 4 else valid)


def number(valid: list[str], bad: list[str] = INTS_BAD) -> st.SearchStrategy[str]:
    return mostly(pick(valid), pick(bad))


def assignments(flag: str, names: list[str]) -> st.SearchStrategy[list[str]]:
    item = st.one_of(st.builds(lambda n, v: f"{n}={v}", pick(names), pick(VALUES)), pick(["x", "=1", "a=b=c"]))
    return mostly(st.just([]), st.lists(item, max_size=3)).map(lambda items: [a for i in items for a in (flag, i)])


def options(*pairs: tuple[str, st.SearchStrategy[str]]) -> st.SearchStrategy[list[str]]:
    """Each option present now and then, in the given order."""
    return st.tuples(*(mostly(st.none(), value.map(lambda v, f=flag: [f, v])) for flag, value in pairs)).map(
        lambda chosen: [a for c in chosen if c for a in c])


def command(name: list[str], required: list[st.SearchStrategy[list[str]]], optional: st.SearchStrategy[list[str]]):
    return st.tuples(*required, optional).map(lambda parts: [*name, *[a for p in parts for a in p]])


def flag(name: str, values: st.SearchStrategy[str]) -> st.SearchStrategy[list[str]]:
    return values.map(lambda v: [name, v])


# Budget flags are always given, and their valid values are tiny: every valid case is short.
BUDGET_RUN = [flag("--max-trials", number(INTS_SMALL)),
              flag("--max-steps", number(["1", "10", "300"], INTS_BAD + [str(10**20), str(10**15)])),
              flag("--max-flops", number(["1e3", "1e5", "3e5"], FLOATS_BAD)),
              flag("--max-wall-s", number(["5"], FLOATS_BAD))]
TRAIN_FLOPS = flag("--max-flops", number(["1", "1e3", "3e4", "1e5"], FLOATS_BAD))

CLI_CASES = {
    "list": st.tuples(st.sampled_from([None, "plants", "learners", "optimizers", "tasks", "decoders", "plantz"]),
                      st.booleans()).map(lambda t: ["list"] + ([t[0]] if t[0] else []) + (["--json"] if t[1] else [])),
    "show": st.tuples(pick(["plant", "plants", "learner", "optimizer", "task", "decoder", "thing"]),
                      pick(PLANTS + LEARNERS + TASKS + OPTIMIZERS + ["barto162", "1296"]),
                      st.booleans()).map(lambda t: ["show", t[0], t[1]] + (["--json"] if t[2] else [])),
    "plugins": st.booleans().map(lambda j: ["plugins"] + (["--json"] if j else [])),
    "run": command(["run"], [flag("--learner", pick(LEARNERS)), flag("--plant", pick(PLANTS)), *BUDGET_RUN,
                             flag("--out", pick(RUN_OUTS))],
                   st.tuples(options(("--seed", pick(SEEDS)), ("--runs", number(["1", "2"], INTS_BAD + ["10001"])),
                                     ("--start", pick(STARTS))),
                             assignments("--param", LEARNER_PARAMS), assignments("--plant-param", PLANT_PARAMS),
                             st.sampled_from([[], ["--keep-going"], ["--json"]])
                             ).map(lambda t: [a for p in t for a in p])),
    "trajectory": command(["trajectory"], [flag("--plant", pick(PLANTS)), flag("--learner", pick(LEARNERS)),
                                           flag("--steps", number(["1", "50", "500"], INTS_BAD + ["1000001"])),
                                           flag("--out", pick(FILE_OUTS))],
                          st.tuples(options(("--seed", pick(SEEDS)), ("--start", pick(STARTS))),
                                    assignments("--param", LEARNER_PARAMS), assignments("--plant-param", PLANT_PARAMS),
                                    st.sampled_from([[], ["--json"]])).map(lambda t: [a for p in t for a in p])),
    "train": command(["train"], [flag("--task", pick(TASKS)), flag("--optimizer", pick(OPTIMIZERS)), TRAIN_FLOPS,
                                 flag("--out", pick(RUN_OUTS))],
                     st.tuples(options(("--hidden", number(["1", "2", "5"], INTS_BAD + ["1001", "1000"])),
                                       ("--activation", pick(ACTIVATIONS)), ("--connectivity", pick(CONNECTIVITIES)),
                                       ("--output", pick(["linear", "softmax", "tanh"])), ("--seed", pick(SEEDS)),
                                       ("--runs", number(["1", "2"], INTS_BAD + ["10001"]))),
                               assignments("--param", OPT_PARAMS), assignments("--task-param", TASK_PARAMS),
                               st.sampled_from([[], ["--json"]])).map(lambda t: [a for p in t for a in p])),
    "check": command(["check", "derivatives"], [],
                     st.tuples(options(("--task", pick(TASKS)),
                                       ("--hidden", number(["1", "3"], INTS_BAD + ["1000001"])),
                                       ("--activation", pick(ACTIVATIONS)), ("--connectivity", pick(CONNECTIVITIES)),
                                       ("--seed", pick(SEEDS))),
                               assignments("--task-param", ["patterns", "per_class", "points", "noise", "nope"]),
                               st.sampled_from([[], ["--json"]])).map(lambda t: [a for p in t for a in p])),
    "report": command(["report"], [pick(["RESULTS", "missing", ".", "blocker", "existing"]).map(lambda r: [r]),
                                   flag("--out", pick(RUN_OUTS))], st.sampled_from([[], ["--json"]])),
    "usage": st.lists(pick(["run", "--bogus", "--learner", "train", "--out", "-x", "help", "list", "--json", "report"]),
                      min_size=1, max_size=4),
}


# ---- task files: the schema's keys (and some others) with values of right and wrong types ----
def toml_value(value) -> str:
    """A TOML literal: strings, integers, floats (inf, nan), booleans, arrays, inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


_WRONG = st.sampled_from([5, -1, 0, 2.7, "lots", "no", True, [], [1], {}, {"a": 1}, math.inf, math.nan, 1e308])


def typed(valid: st.SearchStrategy) -> st.SearchStrategy:
    """`valid` mostly, else a value of a wrong type."""
    return mostly(valid, _WRONG)


NAME_LISTS = lambda names: typed(st.lists(st.sampled_from(names), min_size=1, max_size=2))  # noqa: E731
PARAM_TABLE = mostly(st.just({}), st.dictionaries(
    st.sampled_from(TASK_PARAMS + OPT_PARAMS + LEARNER_PARAMS + PLANT_PARAMS[:-1]),
    st.sampled_from([0, 1, 3, 0.5, 1e-300, 1e308, "abc", "florian", True, "no", [1]]), max_size=2))
TRAINING_KEYS = {
    "tasks": NAME_LISTS(["sin", "xor", "abs", "errorbars", "nope"]),
    "optimizers": typed(st.lists(st.one_of(st.sampled_from(["scg", "gdmom", "rprop", "nope"]),
                                               st.fixed_dictionaries({"name": st.sampled_from(["scg", "qp", 5])},
                                                                     optional={"label": st.sampled_from(["a", "b", 3]),
                                                                               "params": typed(PARAM_TABLE)})),
                                     min_size=1, max_size=2)),
    "seeds": typed(st.sampled_from([1, 2, 100_000])),
    "max_flops": typed(st.sampled_from([1e3, 3e4, 3e4])),
    "network": typed(st.lists(st.fixed_dictionaries({}, optional={
        "label": st.sampled_from(["a", "b", 1]), "hidden": typed(st.sampled_from([1, 2, 2000])),
        "activation": st.sampled_from(["tanh", "logsig", "relu", 1]), "connectivity": st.sampled_from(["full", "x"]),
        "colour": st.just(1)}), max_size=2)),
    "task_params": typed(st.dictionaries(st.sampled_from(["sin", "errorbars", "simpole"]), typed(PARAM_TABLE),
                                             max_size=2)),
    "max_flops_by_task": typed(st.dictionaries(st.sampled_from(["sin", "xor"]), typed(st.just(3e4)),
                                                   max_size=2)),
    "max_wall_s": typed(st.just(30.0)),
    "max_iterations": typed(st.just(10)),
    "description": typed(st.just("fuzz")),
    "colour": _WRONG,
}
CONTROL_KEYS = {
    "plant": typed(st.sampled_from(["barto", "geva", "nope"])),
    "learner": typed(st.sampled_from(["linear", "ase-ace", "random-search", "nope"])),
    "label": typed(st.just("x")),
    "seeds": typed(st.sampled_from([1, 2])),
    "start": typed(st.sampled_from(["barto", "random", "upright"])),
    "max_flops": typed(st.just(1e5)),
    "max_wall_s": typed(st.just(5.0)),
    "stop_on_success": typed(st.booleans()),
    "params": typed(PARAM_TABLE),
    "plant_params": typed(PARAM_TABLE),
    "decoders": typed(st.dictionaries(st.just("mine"), typed(st.just(
        {"theta_deg": [-6, 0, 6], "theta_dot_deg": [-50, 50], "x_m": [0], "x_dot_m": [0]})), max_size=1)),
    "variant": typed(st.lists(st.fixed_dictionaries({}, optional={
        "label": st.sampled_from(["v1", "v2"]), "learner": st.sampled_from(["linear", "nope"]),
        "params": PARAM_TABLE, "seeds": typed(st.just(1))}), max_size=2)),
    "colour": _WRONG,
}


@st.composite
def task_file(draw) -> str:
    kind = draw(mostly(st.sampled_from(["training", "control"]), st.one_of(st.just("other"), _WRONG)))
    keys = TRAINING_KEYS if kind != "control" else CONTROL_KEYS
    required = ["plant", "learner"] if kind == "control" else ["tasks", "optimizers"]
    required = draw(mostly(st.just(required), st.lists(st.sampled_from(required), unique=True)))
    chosen = draw(st.lists(st.sampled_from(sorted(set(keys) - set(required))), unique=True, max_size=4))
    data = {"kind": kind, **{k: draw(keys[k]) for k in required + chosen}}
    if kind == "control":  # tiny budgets, always
        data["max_trials"] = draw(typed(st.sampled_from([1, 2])))
        data["max_steps"] = draw(typed(st.sampled_from([1, 50])))
    elif "max_flops" not in data and not isinstance(data.get("max_flops_by_task"), dict):
        data["max_flops"] = 3e4
    text = "\n".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in data.items()) + "\n"
    return draw(st.one_of(st.just(text), st.just(text[: len(text) // 2]), st.just("kind = = 1\n"))) if draw(
        st.integers(0, 19)) == 0 else text


BENCH = st.tuples(task_file(), mostly(st.just("suite.toml"), pick(["missing.toml", "emptydir", "."])),
                  options(("--seeds", number(["1", "2"], INTS_BAD + ["100000000"])),
                          ),
                  flag("--jobs", number(["1"], ["0", "-1", "abc"])),
                  flag("--out", pick(RUN_OUTS)), st.sampled_from([[], ["--json"]]))
CASES = st.sampled_from([*sorted(CLI_CASES), "bench", "bench"]).flatmap(
    lambda k: CLI_CASES[k].map(lambda a: ("cli", a, None)) if k != "bench"
    else BENCH.map(lambda t: ("bench", ["bench", t[1], *t[2], *t[3], *t[4], *t[5]], t[0])))


# ---- running one case and checking it ----
def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def out_of(argv: list[str]) -> str | None:
    return argv[argv.index("--out") + 1] if "--out" in argv[:-1] else None


def expected_files(argv: list[str], out: Path, stdout: str) -> str | None:
    """What a successful command must have written (None when it did), as a complaint."""
    name = argv[0]
    if name in ("run", "train"):
        if not list(out.glob("*.json")) or not list(out.glob("*.csv")):
            return f"{name} exited 0 without its JSON and CSV in {out}"
    elif name == "trajectory" and not out.is_file():
        return f"trajectory exited 0 without writing {out}"
    elif name == "bench" and not ((out / "summary.csv").exists() or (out / "control-summary.csv").exists()):
        return f"bench exited 0 without a summary in {out}"
    elif name == "report" and not any(out.iterdir()):
        return f"report exited 0 without writing into {out}"
    elif name in ("list", "show", "plugins", "check") and not stdout.strip():
        return f"{name} exited 0 and printed nothing"
    return None


class Fuzzer:
    """Runs cases in fresh folders under `base` (HOME is `base/home`) and records their outcomes."""

    def __init__(self, base: Path, results: Path, capsys) -> None:
        self.base, self.results, self.capsys = base, results, capsys
        self.counts: Counter[str] = Counter()
        self.failures: list[str] = []

    def run(self, kind: str, argv: list[str], text: str | None) -> None:
        work = Path(tempfile.mkdtemp(dir=self.base, prefix="case-"))
        (work / "blocker").write_text("")
        (work / "existing").mkdir()
        (work / "emptydir").mkdir()
        if text is not None:
            (work / "suite.toml").write_text(text)
        argv = [str(self.results) if a == "RESULTS" else a for a in argv]
        out = out_of(argv)
        out_path = (work / out) if out is not None else None
        out_existed = out_path is not None and out_path.exists()
        home = self.base / "home"
        before, home_before = tree(work), tree(home)
        self.capsys.readouterr()
        problem, code = None, None
        old_cwd = os.getcwd()
        os.chdir(work)
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        signal.alarm(TIME_LIMIT_S)
        try:
            code = main(argv)
        except Hang:
            self.counts["hangs"] += 1
            problem = f"no result within {TIME_LIMIT_S} s"
        except BaseException as exc:  # noqa: BLE001 - anything escaping main() is a traceback
            self.counts["tracebacks"] += 1
            problem = "traceback: " + "".join(traceback.format_exception_only(exc)).strip().splitlines()[-1]
            problem += " at " + traceback.extract_tb(exc.__traceback__)[-1].filename.split("/")[-1] + ":" + str(
                traceback.extract_tb(exc.__traceback__)[-1].lineno)
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
            os.chdir(old_cwd)
        captured = self.capsys.readouterr()
        self.counts["cases"] += 1
        if LOG:
            with open(LOG, "a", encoding="utf-8") as log:
                log.write(json.dumps({"argv": argv, "code": code, "err": captured.err[-300:], "file": text}) + "\n")
        if problem is None:
            self.counts[f"exit-{code}"] += 1
            self.counts[f"{argv[0] if argv else ''} exit-{code}"] += 1
            problem = self.check(argv, code, captured.out, captured.err, work, out, out_path, out_existed, before,
                                 home_before, home)
        shutil.rmtree(work, ignore_errors=True)
        if problem is not None:
            report = f"{problem}\n  poleharness {' '.join(repr(a) if not a or ' ' in a else a for a in argv)}"
            if text is not None:
                report += "\n  suite.toml:\n    " + text.replace("\n", "\n    ")
            if not LONG:
                pytest.fail(report, pytrace=False)
            self.failures.append(report)

    def check(self, argv, code, stdout, stderr, work, out, out_path, out_existed, before, home_before, home):
        if code not in (0, 2):
            self.counts["other-exit"] += 1
            return f"exit {code} (stderr: {stderr.strip()[:300]!r})"
        if code == 2 and (stderr.count("\n") != 1 or not stderr.startswith("error: ")):
            self.counts["not-one-line"] += 1
            return f"exit 2 without exactly one 'error:' line on stderr: {stderr[:500]!r}"
        new = tree(work) - before
        def inside(p: str) -> bool:  # under --out, or a folder made on the way to it
            if out_path is None:
                return False
            path, target = (work / p).resolve(), out_path.resolve()
            return path.is_relative_to(target) or (path.is_dir() and target.is_relative_to(path))

        outside = sorted(p for p in new if not inside(p))
        home_new = sorted(p for p in tree(home) - home_before if not p.startswith(".cache"))
        if outside or home_new:
            self.counts["files-outside-out"] += 1
            return f"files outside --out {out!r}: {(outside + home_new)[:5]}"
        if code == 2 and out_path is not None and not out_existed and out_path.exists():
            self.counts["out-left-after-error"] += 1
            return f"--out {out!r} created by a command that failed: {stderr.strip()}"
        if code == 0 and out_path is not None:
            complaint = expected_files(argv, out_path, stdout)
            if complaint:
                self.counts["exit-0-without-files"] += 1
                return complaint
        elif code == 0:
            complaint = expected_files(argv, work, stdout)
            if complaint:
                self.counts["exit-0-without-files"] += 1
                return complaint
        return None


def _on_alarm(signum, frame):
    raise Hang()


@pytest.fixture(scope="module")
def results_folder(tmp_path_factory) -> Path:
    """A small bench output folder for `report` to read (made once, read only by the cases)."""
    root = tmp_path_factory.mktemp("fuzz-results")
    suite = root / "suite.toml"
    suite.write_text('kind = "training"\ntasks = ["sin"]\noptimizers = ["scg"]\nseeds = 1\nmax_flops = 3e4\n')
    assert main(["bench", str(suite), "--out", str(root / "bench"), "--jobs", "1"]) == 0
    return root / "bench"


def test_fuzz_the_command_line_and_task_files(tmp_path, monkeypatch, capsys, results_folder):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(home / ".cache"))
    monkeypatch.delenv("POLEHARNESS_STRICT_PLUGINS", raising=False)
    fuzzer = Fuzzer(tmp_path, results_folder, capsys)

    @settings(max_examples=EXAMPLES, database=None, deadline=None, derandomize=not LONG,
              suppress_health_check=list(HealthCheck))
    @given(case=CASES)
    def one(case):
        fuzzer.run(*case)

    one()
    summary = dict(sorted(fuzzer.counts.items()))
    with capsys.disabled():
        print(f"\nfuzz: {json.dumps(summary)}")
        for failure in fuzzer.failures[:50]:
            print(failure)
    report_to = os.environ.get("POLEHARNESS_FUZZ_REPORT")
    if report_to:
        Path(report_to).write_text(json.dumps({"counts": summary, "failures": fuzzer.failures}, indent=1))
    assert fuzzer.counts["cases"] >= min(EXAMPLES, 100)
    assert not fuzzer.failures, f"{len(fuzzer.failures)} failing cases"
