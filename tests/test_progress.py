"""Progress reporting: stages and one advance per Ipopt iteration (through its callback)."""

from __future__ import annotations

from casretarget.base import progress
from casretarget.config.problem import problem_from_dict
from casretarget.pipeline import smooth

SMALL = {
    "name": "small",
    "robot": "g1",
    "input": {"synthetic": {"kind": "squat", "duration_s": 1.0}, "joint_map": "g1_opensim"},
    "dt": 0.04,
    "n_basis": 6,
    "solver": {"name": "ipopt", "options": {"max_iter": 8}},
}


class Recorder:
    def __init__(self) -> None:
        self.events: list[tuple] = []

    def start(self, name, total, nested):
        self.events.append(("start", name, nested))
        return name

    def advance(self, handle, info):
        self.events.append(("advance", handle, info))

    def finish(self, handle, nested):
        self.events.append(("finish", handle, nested))


def test_no_reporter_costs_nothing_and_shows_nothing():
    assert not progress.active()
    with progress.stage("x"):
        progress.advance("ignored")  # no reporter: nothing happens, nothing raised


def test_stages_nest_and_ipopt_iterations_advance_the_solve_stage():
    rec = Recorder()
    with progress.reporting(rec), progress.stage("run"):
        r = smooth(problem_from_dict(SMALL))
    assert not progress.active()
    starts = [e[1] for e in rec.events if e[0] == "start"]
    assert starts == ["run", "read and map the input", "build the NLP", "solve (ipopt)"]
    assert all(e[2] for e in rec.events if e[0] == "start" and e[1] != "run")  # nested
    steps = [e for e in rec.events if e[0] == "advance" and e[1] == "solve (ipopt)"]
    # Ipopt calls its iteration callback at iterations 0 .. iter_count
    assert len(steps) == r.solve.iterations + 1
    assert steps[0][2].startswith("iteration 0, objective ")
    assert rec.events[-1] == ("finish", "run", False)


def test_rich_display_runs_on_stderr(capsys):
    with progress.show(enabled=True), progress.stage("demo", total=2):
        progress.advance("one")
        progress.advance("two")
    assert "demo" in capsys.readouterr().err
