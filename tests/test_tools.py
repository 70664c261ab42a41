"""tools/provenance.py (stamps of benchmark outputs) and tools/mutation.py (its report)."""

from __future__ import annotations

import datetime as dt
import hashlib
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load_tool(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def prov():
    return load_tool("provenance")


def _head() -> str:
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() or "unknown"


def test_stamp_records_commit_command_date_machine_and_digest(prov, tmp_path):
    f = tmp_path / "table.csv"
    f.write_text("a,b\n1,2\n")
    before = dt.datetime.now(dt.timezone.utc).replace(microsecond=0)
    side = prov.stamp(f, ROOT / "tools" / "bench_x.py", ["--quick", "a b"], cap=3000)
    assert side == tmp_path / "table.csv.meta.json"
    meta = json.loads(side.read_text())
    assert meta["file"] == "table.csv" and meta["cap"] == 3000 and meta["stale"] is None
    assert meta["commit"] == _head()
    assert meta["command"] == "python tools/bench_x.py --quick 'a b'"  # shell-quoted
    when = dt.datetime.strptime(meta["date_utc"], "%Y-%m-%dT%H:%M:%SZ").replace(
        tzinfo=dt.timezone.utc
    )
    assert before <= when <= dt.datetime.now(dt.timezone.utc)
    assert meta["machine"]["nproc"] == len(os.sched_getaffinity(0))
    assert meta["machine"]["cpu_count"] == os.cpu_count()
    assert meta["packages"]["numpy"] and meta["packages"]["casadi"]
    assert meta["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest()
    assert isinstance(meta["dirty"], bool)
    assert prov.check(f) is None
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_check_reports_missing_changed_and_stale(prov, tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("x\n")
    assert "no t.csv.meta.json" in prov.check(f)
    prov.stamp(f, __file__, [])
    f.write_text("y\n")
    assert "changed since it was stamped" in prov.check(f)
    prov.mark_stale(f, "made before the fix", "python tools/bench_solvers.py")
    meta = json.loads(prov.sidecar(f).read_text())
    assert meta["stale"] == "made before the fix" and meta["command"].startswith("python tools")
    assert prov.check(f) == f"{f}: stale: made before the fix"
    assert prov.main(["check", str(f)]) == 1


def test_header_is_one_comment_line(prov):
    line = prov.header(ROOT / "tools" / "bench_kinematics.py", ["--frames", "20"])
    assert line.startswith("# provenance: commit ") and "\n" not in line
    assert "'python tools/bench_kinematics.py --frames 20'" in line
    assert f"nproc {len(os.sched_getaffinity(0))}" in line


def test_every_tool_stamps_or_prints_its_provenance():
    for tool in sorted((ROOT / "tools").glob("*.py")):
        if tool.name in ("provenance.py", "bench_speed.py"):
            continue
        text = tool.read_text()
        assert "provenance.stamp(" in text or "provenance.header(" in text, tool.name


def test_every_bench_file_has_a_stamp(prov):
    bench = ROOT / "results" / "bench"
    files = [f for f in bench.iterdir() if not f.name.endswith(prov.SUFFIX)]
    assert files
    for f in files:
        meta = json.loads(prov.sidecar(f).read_text())
        assert meta["commit"] and meta["command"].startswith("python tools/"), f.name
        assert meta["sha256"] == prov.sha256(f), f"{f.name} changed without a new stamp"


def test_mutation_summary_and_report(tmp_path):
    import shutil
    import sys

    if shutil.which("mutmut", path=str(Path(sys.executable).parent)) is None:
        pytest.skip("tools/mutation.py needs mutmut: pip install -e '.[mutation]'")
    mut = load_tool("mutation")
    status = {"m.x_1": "killed", "m.x_2": "survived", "m.x_3": "timeout", "m.x_4": "killed"}
    status["m.x_5"] = "no tests"
    r = {"module": "base/x.py", "tests": ["tests/t.py"], "status": status, "wall_s": 1.25}
    r["diffs"] = {"m.x_2": "- a < b\n+ a <= b"}
    row = mut.summary(r)
    assert (row["mutants"], row["killed"], row["survived"], row["timeout"]) == (5, 2, 1, 1)
    assert row["other"] == 1 and row["survived_pct"] == 20.0 and row["unjustified"] == 1
    mut.EQUIVALENT["m.x_2"] = "same at the only point where they differ"
    try:
        assert mut.summary(r)["equivalent"] == 1 and mut.summary(r)["unjustified"] == 0
        mut.write_report([r], tmp_path, ["base/x.py"])
    finally:
        del mut.EQUIVALENT["m.x_2"]
    md = (tmp_path / "mutation.md").read_text()
    assert "| casretarget/base/x.py | 5 | 2 | 1 | 1 | 1 | 20.0 | 1 | 0 |" in md
    assert "same at the only point" in md and "+ a <= b" in md
    assert (tmp_path / "mutation.csv.meta.json").is_file()
    raw = json.loads((tmp_path / "mutation.json").read_text())
    assert raw["command"] == "python tools/mutation.py base/x.py"
    assert raw["results"][0]["status"] == status
    assert mut.main(["--rewrite", "--out", str(tmp_path)]) == 0  # without the equivalent now
    md = (tmp_path / "mutation.md").read_text()
    assert "NOT JUSTIFIED" in md and "python tools/mutation.py base/x.py" in md
    cfg = tmp_path / "setup.cfg"
    cfg.write_text("[metadata]\nname = x\n")
    mut.configure(tmp_path, "base/x.py", ["tests/a.py", "tests/b.py"])
    text = cfg.read_text()
    assert "only_mutate = casretarget/base/x.py" in text
    assert "pytest_add_cli_args_test_selection =\n    tests/a.py\n    tests/b.py" in text
    assert mut.main(["--list"]) == 0
    assert set(mut.DEFAULT_MODULES) <= set(mut.MODULE_TESTS)
    for tests in mut.MODULE_TESTS.values():
        assert all((ROOT / t).is_file() for t in tests)


def test_mutation_tool_runs_from_the_command_line():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "mutation.py"), "--list"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and "base/bspline.py: tests/test_bspline.py" in out.stdout


def test_mutation_merge_keeps_the_other_modules_with_their_commands(tmp_path):
    mut = load_tool("mutation")
    prev = tmp_path / "mutation.json"
    assert mut.merge_results([{"module": "a.py"}], prev) == [{"module": "a.py"}]  # no file
    old = {
        "command": "python tools/mutation.py",
        "results": [{"module": "a.py", "v": 1}, {"module": "b.py", "v": 1, "command": "own"}],
    }
    prev.write_text(json.dumps(old))
    new = [{"module": "a.py", "v": 2, "command": "python tools/mutation.py a.py --merge"}]
    merged = mut.merge_results(new, prev)
    assert merged == [{"module": "b.py", "v": 1, "command": "own"}, new[0]]
    old["results"][1].pop("command")
    prev.write_text(json.dumps(old))
    assert mut.merge_results(new, prev)[0]["command"] == "python tools/mutation.py"
