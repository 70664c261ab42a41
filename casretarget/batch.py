"""``casretarget batch``: many problems in parallel (local processes or Ray), resumable.

Every problem goes to ``<out>/<problem name>/``, the folder ``casretarget run`` writes, built
atomically by :func:`casretarget.pipeline.run`; after it, :data:`STAMP` (``batch.json``)
records what the result was computed from (:func:`task_key`). A later batch skips a problem
(``cached``) whose folder holds ``report.json``, ``trajectory.csv`` and a stamp with the
same key, unless ``force``. A failing problem becomes a row with its ``error`` and never
stops the others; an interrupted batch leaves every finished folder intact (unfinished ones
are only ever temporary siblings, removed on the way out).

Engines: ``local`` = a process pool of ``jobs`` workers (``spawn``: the progress display
runs a thread, and a fork of a threaded process may deadlock; one solve per worker with
``OMP_NUM_THREADS=1``, the MUMPS setting measured fastest in ``casretarget/__init__.py``),
``jobs == 1`` runs in this process; ``ray`` = one Ray task per problem (``num_cpus=1``) on a
local instance or the cluster at ``address`` (the problem files, inputs and ``out`` must be at
the same paths on every node, e.g. a shared file system).

Outputs: ``summary.csv`` (:data:`SUMMARY_COLUMNS`, SI units as in ``report.json``),
``summary.md`` (the same rounded, in mm, deg, ms), ``summary.png``
(:func:`casretarget.output.figures`-style distributions: tracking error, CoP margin, time per
frame; failures in red).
"""

from __future__ import annotations

import contextlib
import glob as globlib
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.base.atomic import atomic_write_text, tidy_after_kill
from casretarget.base.data_paths import resolve_input_path
from casretarget.base.errors import CasretargetError, ConfigError, unknown_name
from casretarget.base.pool import cpu_count
from casretarget.config.problem import Problem, load_problem

STAMP = "batch.json"
STAMP_FORMAT = 1
ENGINES = ("local", "ray")
SUMMARY_COLUMNS = [
    "name",
    "robot",
    "input",
    "n_frames",
    "success",
    "status",
    "within_tolerance",
    "tracking_rmse_rad",
    "build_time_s",
    "solve_time_s",
    "fell",
    "min_cop_margin_m",
    "max_foot_slip_m",
    "cached",
    "error",
    "wall_time_s",  # added after the columns: seconds this batch spent on the row
]
RAY_MISSING = (
    "--engine ray needs Ray, which is not installed: pip install 'casretarget[cluster]' "
    "(or pip install 'ray>=2.9')"
)


@dataclass(frozen=True)
class Task:
    """One problem of a batch (plain data: pickled to worker processes / Ray tasks).

    Attributes:
        name: Problem name (the result folder's name).
        problem_path: Absolute path of the problem YAML.
        out_dir: Absolute path of the result folder.
        key: Cache key (:func:`task_key`).
        simulate: Run the MuJoCo check.
        record: Write ``recording.rrd`` and figures.
        export: Export format (:data:`casretarget.output.export.FORMATS`) or None.
        fps: Export frame rate [1/s].
        export_only: The result is cached; only its export is missing.
    """

    name: str
    problem_path: str
    out_dir: str
    key: dict
    simulate: bool
    record: bool
    export: str | None = None
    fps: float = 50.0
    export_only: bool = False


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def input_digest(problem: Problem) -> str:
    """SHA-256 of what the problem reads: the input file's bytes (or the synthetic spec) and
    the joint map file's bytes."""
    from casretarget.robots.joint_map import JOINT_MAPS_DIR

    h = hashlib.sha256()
    spec = problem.input
    if spec.file is not None:
        h.update(_sha256_file(resolve_input_path(spec.file, problem.path)).encode())
    else:
        h.update(json.dumps(spec.synthetic, sort_keys=True, default=str).encode())
    jm = Path(spec.joint_map)
    if jm.suffix not in (".yaml", ".yml"):
        jm = JOINT_MAPS_DIR / f"{spec.joint_map}.yaml"
    if jm.is_file():
        h.update(_sha256_file(jm).encode())
    return h.hexdigest()


def task_key(problem: Problem, simulate: bool, record: bool) -> dict:
    """What a cached result must have been computed from.

    Returns:
        ``format``, ``version`` (package), ``problem_sha256`` (problem file bytes),
        ``input_sha256`` (:func:`input_digest`), ``simulate``, ``record`` (a result made with
        ``--no-sim`` does not stand in for one with the MuJoCo check).
    """
    import casretarget

    assert problem.path is not None
    return {
        "format": STAMP_FORMAT,
        "version": casretarget.__version__,
        "problem_sha256": _sha256_file(Path(problem.path)),
        "input_sha256": input_digest(problem),
        "simulate": bool(simulate),
        "record": bool(record),
    }


def is_fpca_problem(path: Path) -> bool:
    """Whether a YAML file is an FPCA problem (top-level ``classes``), not a run problem."""
    try:
        from casretarget.base.yaml_io import read_yaml

        raw = read_yaml(path, "problem")
    except CasretargetError:
        return False  # the run-problem loader reports what is wrong with it
    return isinstance(raw, dict) and "classes" in raw


def collect_problem_files(problems: Iterable[str], patterns: Iterable[str] = ()) -> list[Path]:
    """The problem files named and matched by ``--glob`` patterns, in order, without repeats.

    Raises:
        ConfigError: A named file does not exist, a pattern matches nothing, or no file at all.
    """
    out: list[Path] = []
    for p in problems:
        if not Path(p).is_file():
            raise ConfigError(f"problem file {p} does not exist")
        out.append(Path(p))
    for pat in patterns:
        hits = sorted(globlib.glob(pat, recursive=True))
        if not hits:
            raise ConfigError(f"--glob {pat!r} matches no file")
        for h in map(Path, hits):
            if h.is_file() and is_fpca_problem(h):  # `problems/*.yaml` holds one
                print(
                    f"casretarget: batch skips {h}: an FPCA problem (run: casretarget fpca {h})",
                    file=sys.stderr,
                )
            elif h.is_file():
                out.append(h)
    seen: set[Path] = set()
    unique: list[Path] = []
    for f in out:
        if f.resolve() not in seen:
            seen.add(f.resolve())
            unique.append(f)
    if not unique:
        raise ConfigError("batch: no problem files (give PROBLEM.yaml... or --glob PATTERN)")
    return unique


def plan_tasks(
    files: list[Path],
    out: Path,
    simulate: bool = True,
    record: bool = True,
    export: str | None = None,
    fps: float = 50.0,
) -> list[Task]:
    """Load and check every problem file (all before any solve) and make the tasks.

    Raises:
        ConfigError: A problem file is invalid (its own message) or two problems share a name.
    """
    tasks: list[Task] = []
    by_name: dict[str, Path] = {}
    for f in files:
        problem = load_problem(f)
        if problem.name in by_name:
            raise ConfigError(
                f"{f}: name {problem.name!r} is also the name of {by_name[problem.name]}; "
                "every problem of a batch needs its own name (its output folder)"
            )
        by_name[problem.name] = f
        tasks.append(
            Task(
                problem.name,
                str(Path(f).resolve()),
                str((out / problem.name).resolve()),
                task_key(problem, simulate, record),
                simulate,
                record,
                export,
                fps,
            )
        )
    return tasks


def _read_json(path: Path) -> dict | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return d if isinstance(d, dict) else None


def cached_report(task: Task) -> dict | None:
    """The folder's report when it holds a complete result for ``task.key``, else None."""
    d = Path(task.out_dir)
    if not (d / "trajectory.csv").is_file():
        return None
    stamp = _read_json(d / STAMP)
    if stamp is None or stamp.get("key") != task.key:
        return None
    return _read_json(d / "report.json")


def summary_row(name: str, rep: dict, cached: bool, wall_time_s: float) -> dict:
    """One ``summary.csv`` row from a ``report.json`` (SI units)."""
    sim = rep.get("simulation") or {}
    s = rep.get("solver", {})
    return {
        "name": name,
        "robot": rep.get("robot"),
        "input": rep.get("input", {}).get("source"),
        "n_frames": rep.get("n_frames"),
        "success": bool(s.get("success")),
        "status": s.get("status"),
        "within_tolerance": bool(all(rep.get("within_tolerance", {}).values())),
        "tracking_rmse_rad": rep.get("tracking_rmse_rad"),
        "build_time_s": s.get("build_time_s"),
        "solve_time_s": s.get("solve_time_s"),
        "fell": sim.get("fell"),
        "min_cop_margin_m": sim.get("min_cop_margin_m"),
        "max_foot_slip_m": sim.get("max_foot_slip_m"),
        "cached": cached,
        "error": "",
        "wall_time_s": wall_time_s,
        "solver": s.get("name"),
    }


def error_row(task: Task, error: str, wall_time_s: float) -> dict:
    """The row of a problem that raised instead of producing a result."""
    row: dict = {c: None for c in SUMMARY_COLUMNS}
    row.update(
        name=task.name,
        success=False,
        status="error",
        within_tolerance=False,
        cached=False,
        error=error,
        wall_time_s=wall_time_s,
    )
    return row


def row_ok(row: dict) -> bool:
    """Did the problem succeed, as ``casretarget run``'s exit status 0 means it.

    The solver succeeded and every ``within_tolerance`` holds (the ``unconstrained``
    baseline counts as succeeded whenever it ran).
    """
    if _error_text(row):
        return False
    if row.get("solver") == "unconstrained":
        return True
    return bool(row.get("success")) and bool(row.get("within_tolerance"))


def _error_text(row: dict) -> str:
    e = row.get("error")
    return e if isinstance(e, str) else ""


def _one_line(text: object) -> str:
    return " | ".join(line.strip() for line in str(text).splitlines() if line.strip())


def run_task(task: Task) -> dict:
    """Solve (or only export) one problem; never raises for the problem's own failures.

    Returns:
        Its :func:`summary_row` (``error`` set when it raised).
    """
    t0 = time.perf_counter()
    try:
        if not task.export_only:
            from casretarget.pipeline import run

            problem = load_problem(task.problem_path)
            rep = run(problem, Path(task.out_dir), simulate=task.simulate, record=task.record)
            stamp = {"key": task.key, "problem_file": task.problem_path, "time": time.time()}
            atomic_write_text(Path(task.out_dir) / STAMP, json.dumps(stamp, indent=2))
        else:
            rep = _read_json(Path(task.out_dir) / "report.json") or {}
        if task.export:
            from casretarget.output.export import export_result

            export_result(task.out_dir, task.export, task.fps)
        return summary_row(task.name, rep, task.export_only, time.perf_counter() - t0)
    except (KeyboardInterrupt, SystemExit):
        raise
    except CasretargetError as e:
        return error_row(task, _one_line(e), time.perf_counter() - t0)
    except Exception as e:  # a bug in one problem must not stop the others
        return error_row(task, f"{type(e).__name__}: {_one_line(e)}", time.perf_counter() - t0)


def _run_serial(tasks: list[Task], on_row: Callable[[dict], None]) -> None:
    for t in tasks:
        on_row(run_task(t))


def _run_local(tasks: list[Task], jobs: int, on_row: Callable[[dict], None]) -> None:
    """A spawned process pool (:func:`casretarget.base.pool.run_pool`)."""
    from casretarget.base.pool import run_pool

    run_pool(run_task, tasks, jobs, lambda _task, row: on_row(row))


def _ray_module():
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


def _run_ray(
    tasks: list[Task], address: str | None, jobs: int | None, on_row: Callable[[dict], None]
) -> None:
    ray = _ray_module()
    started = not ray.is_initialized()
    if started:
        kw: dict = {"address": address, "include_dashboard": False, "log_to_driver": False}
        if address is None and jobs:
            kw["num_cpus"] = jobs
        ray.init(**kw)
    remote = ray.remote(num_cpus=1, max_retries=0)(run_task).options(
        runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "CASRETARGET_THREADS": "1"}}
    )
    refs = {remote.remote(t): t for t in tasks}
    try:
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    row = ray.get(ref)
                except Exception as e:  # the worker died (killed, out of memory)
                    row = error_row(refs[ref], f"Ray task failed: {_one_line(e)}", float("nan"))
                on_row(row)
    except BaseException:
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)  # kills the worker, as the local pool does
        raise
    finally:
        if started:
            ray.shutdown()


def _remove_partial(tasks: Iterable[Task]) -> None:
    """Tidy up after killed workers (:func:`casretarget.base.atomic.tidy_after_kill`)."""
    for t in tasks:
        tidy_after_kill(t.out_dir)


@dataclass
class BatchResult:
    """What :func:`run_batch` did.

    Attributes:
        rows: One :func:`summary_row` per problem, in input order (finished ones only when
            interrupted).
        wall_time_s: Wall time of the whole batch [s].
        out: The output folder.
    """

    rows: list[dict]
    wall_time_s: float
    out: Path

    @property
    def failed(self) -> list[str]:
        """Names of the problems that did not succeed (:func:`row_ok`)."""
        return [r["name"] for r in self.rows if not row_ok(r)]


def run_batch(
    tasks: list[Task],
    out: Path,
    jobs: int | None = None,
    engine: str = "local",
    address: str | None = None,
    force: bool = False,
    progress: bool = True,
) -> BatchResult:
    """Run every task, skipping cached results, and write the dataset report.

    Args:
        tasks: From :func:`plan_tasks`.
        out: Output folder (``summary.csv|md|png`` go there).
        jobs: Parallel solves (default: the CPU count; Ray: the local instance's CPUs).
        engine: ``local`` or ``ray``.
        address: Ray cluster address (``auto``, ``HOST:PORT``); None starts a local instance.
        force: Recompute cached results.
        progress: Show the progress bar (stderr).

    Returns:
        The rows; on Ctrl-C the report of the finished ones is written, then
        KeyboardInterrupt propagates.
    """
    if engine not in ENGINES:
        raise ConfigError(unknown_name("engine", engine, ENGINES, "--engine"))
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {jobs}")
    if engine == "ray":
        _ray_module()
    t0 = time.perf_counter()
    rows: dict[str, dict] = {}
    todo: list[Task] = []
    for t in tasks:
        rep = None if force else cached_report(t)
        if rep is None:
            todo.append(t)
            continue
        rows[t.name] = summary_row(t.name, rep, True, 0.0)
        if t.export and not (Path(t.out_dir) / _export_name(t.export)).is_file():
            todo.append(_replace(t, export_only=True))
    exporting = {t.name for t in todo if t.export_only}
    with _progress(len(tasks), progress) as bar:
        for r in rows.values():
            if r["name"] not in exporting:
                bar(r)

        def on_row(row: dict) -> None:
            if row["name"] in exporting:  # a cached result: keep its row, add the export error
                row = {**rows[row["name"]], "error": row["error"]}
            rows[row["name"]] = row
            bar(row)

        try:
            if engine == "ray":
                _run_ray(todo, address, jobs, on_row)
            elif (jobs or os.cpu_count() or 1) == 1 or len(todo) <= 1:
                _run_serial(todo, on_row)
            else:
                _run_local(todo, min(jobs or cpu_count(), len(todo)), on_row)
        except BaseException:
            _remove_partial(todo)
            _finish(tasks, rows, out, t0)
            raise
    return _finish(tasks, rows, out, t0)


def _replace(t: Task, **changes) -> Task:
    return Task(**{**asdict(t), **changes})


def _export_name(fmt: str) -> str:
    from casretarget.output.export import FORMATS

    return FORMATS[fmt]


def _finish(tasks: list[Task], rows: dict[str, dict], out: Path, t0: float) -> BatchResult:
    ordered = [rows[t.name] for t in tasks if t.name in rows]
    result = BatchResult(ordered, time.perf_counter() - t0, out)
    if ordered:
        write_summary(result)
    return result


@contextlib.contextmanager
def _progress(total: int, enabled: bool) -> Iterator[Callable[[dict], None]]:
    """A rich progress bar on stderr (done / cached / failed, ETA) and one line per problem."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    counts = {"done": 0, "cached": 0, "failed": 0}
    prog = Progress(
        TextColumn("batch"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[counts]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
        disable=not enabled,
    )

    def fmt() -> str:
        return f"done {counts['done']} · cached {counts['cached']} · failed {counts['failed']}"

    tid = prog.add_task("batch", total=total, counts=fmt())

    def update(row: dict) -> None:
        key = "failed" if not row_ok(row) else ("cached" if row["cached"] else "done")
        counts[key] += 1
        prog.update(tid, advance=1, counts=fmt())
        if enabled:
            prog.console.print(row_line(row), highlight=False, soft_wrap=True)

    with prog:
        yield update


def _num(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def row_line(row: dict) -> str:
    """One readable line for a row (mm, deg, s; rounded)."""
    if _error_text(row):
        return f"{row['name']}: ERROR {row['error']}"
    state = "ok" if row_ok(row) else "FAILED"
    parts = [f"{row['name']}: {state}" + (" (cached)" if row["cached"] else "")]
    parts.append(f"{row['status']}")
    parts.append(f"tracking {math.degrees(_num(row['tracking_rmse_rad'])):.2f} deg")
    if not row["within_tolerance"]:
        parts.append("outside tolerance")
    if row.get("fell") is not None:
        parts.append("FELL" if row["fell"] else "stands")
        parts.append(f"CoP margin {1e3 * _num(row['min_cop_margin_m']):.0f} mm")
        parts.append(f"foot slip {1e3 * _num(row['max_foot_slip_m']):.1f} mm")
    solve = _num(row["build_time_s"]) + _num(row["solve_time_s"])
    parts.append(f"{solve:.1f} s")
    return " · ".join(parts)


def summary_frame(rows: list[dict]) -> pd.DataFrame:
    """The ``summary.csv`` table (exactly :data:`SUMMARY_COLUMNS`)."""
    df = pd.DataFrame(rows)
    for c in SUMMARY_COLUMNS:
        if c not in df.columns:
            df[c] = None
    return df[SUMMARY_COLUMNS]


def _fmt(v, scale: float = 1.0, digits: int = 1) -> str:
    x = _num(v)
    return "" if not math.isfinite(x) else f"{scale * x:.{digits}f}"


def summary_markdown(result: BatchResult) -> str:
    """``summary.md``: totals, then one row per problem in mm, deg, ms and %."""
    rows = result.rows
    n = len(rows)
    ok = sum(row_ok(r) for r in rows)
    cached = sum(bool(r["cached"]) for r in rows)
    lines = [
        f"# Batch summary: {n} problems",
        "",
        f"- succeeded: {ok} ({100.0 * ok / max(n, 1):.0f} %), failed: {n - ok}, "
        f"cached (not recomputed): {cached}",
        f"- wall time of this batch: {result.wall_time_s:.1f} s",
    ]
    if result.failed:
        lines.append(f"- failed: {', '.join(result.failed)}")
    lines += [
        "",
        "| problem | robot | frames | ok | status | tracking RMSE [deg] | CoP margin [mm] "
        "| foot slip [mm] | fell | time/frame [ms] | cached | error |",
        "|---|---|---:|---|---|---:|---:|---:|---|---:|---|---|",
    ]
    for r in rows:
        frames = _num(r["n_frames"])
        per = (_num(r["build_time_s"]) + _num(r["solve_time_s"])) / frames if frames else math.nan
        fell = "" if r.get("fell") is None else ("yes" if r["fell"] else "no")
        lines.append(
            f"| {r['name']} | {r['robot'] or ''} | {_fmt(frames, digits=0)} | "
            f"{'yes' if row_ok(r) else 'NO'} | {r['status'] or ''} | "
            f"{_fmt(r['tracking_rmse_rad'], 180 / math.pi, 2)} | "
            f"{_fmt(r['min_cop_margin_m'], 1e3, 0)} | {_fmt(r['max_foot_slip_m'], 1e3, 1)} | "
            f"{fell} | {_fmt(per, 1e3, 0)} | {'yes' if r['cached'] else ''} | "
            f"{_error_text(r).replace('|', '/')} |"
        )
    return "\n".join(lines) + "\n"


def write_summary(result: BatchResult) -> None:
    """Write ``summary.csv``, ``summary.md`` and ``summary.png`` into ``result.out``."""
    out = Path(result.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(
        out / "summary.csv",
        summary_frame(result.rows).to_csv(index=False, float_format="%.9g"),
    )
    atomic_write_text(out / "summary.md", summary_markdown(result))
    plot_summary(out / "summary.png", result.rows)


def plot_summary(path: Path, rows: list[dict]) -> None:
    """Distributions of tracking error [deg], CoP margin [mm] and time per frame [ms].

    Succeeded problems as a histogram plus one dot each; failed ones as red crosses on the
    axis (their values when they have any).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = pd.DataFrame(rows)
    ok = np.array([row_ok(r) for r in rows])
    frames = pd.to_numeric(df["n_frames"], errors="coerce").to_numpy(float)
    per_frame = 1e3 * (
        pd.to_numeric(df["build_time_s"], errors="coerce").to_numpy(float)
        + pd.to_numeric(df["solve_time_s"], errors="coerce").to_numpy(float)
    )
    panels = [
        ("tracking RMSE [deg]", np.degrees(_col(df, "tracking_rmse_rad"))),
        ("min CoP margin in MuJoCo [mm]", 1e3 * _col(df, "min_cop_margin_m")),
        ("build + solve time per frame [ms]", per_frame / np.where(frames > 0, frames, np.nan)),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
    for ax, (label, v) in zip(axes, panels, strict=True):
        _panel(ax, label, v, ok)
    fig.suptitle(
        f"{len(rows)} problems: {int(ok.sum())} succeeded, {int((~ok).sum())} failed (red x)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _col(df: pd.DataFrame, name: str) -> np.ndarray:
    return pd.to_numeric(df[name], errors="coerce").to_numpy(float)


def _panel(ax, label: str, v: np.ndarray, ok: np.ndarray) -> None:
    good = v[ok & np.isfinite(v)]
    bad_idx = np.flatnonzero(~ok)
    ax.set_xlabel(label)
    ax.set_ylabel("problems")
    if not np.isfinite(v).any():
        ax.text(0.5, 0.5, "no values (e.g. --no-sim)", ha="center", va="center",
                transform=ax.transAxes, color="grey")  # fmt: skip
    if len(good):
        ax.hist(good, bins=min(30, max(5, len(good) // 2)), color="tab:blue", alpha=0.35)
        ax.plot(good, np.zeros_like(good), "o", color="tab:blue", ms=6, clip_on=False)
    if len(bad_idx):
        fin = np.isfinite(v[bad_idx])
        xs = v[bad_idx][fin]
        if len(xs):
            ax.plot(xs, np.zeros_like(xs), "x", color="red", ms=9, mew=2, clip_on=False)
        if (~fin).any():
            ax.set_title(f"{int((~fin).sum())} failed without a value", color="red", fontsize=9)
    ax.set_ylim(bottom=-0.05 * max(ax.get_ylim()[1], 1.0))


def print_summary(result: BatchResult, file=None) -> None:
    """End-of-run lines: counts, medians (deg, mm, %), the failed problems."""
    file = file or sys.stdout
    rows = result.rows
    n = len(rows)
    ok = [r for r in rows if row_ok(r)]
    cached = sum(bool(r["cached"]) for r in rows)
    print(
        f"batch: {n} problems, {len(ok)} succeeded ({100.0 * len(ok) / max(n, 1):.0f} %), "
        f"{n - len(ok)} failed, {cached} cached; {result.wall_time_s:.1f} s",
        file=file,
    )
    trk = [math.degrees(_num(r["tracking_rmse_rad"])) for r in ok]
    trk = [x for x in trk if math.isfinite(x)]
    if trk:
        print(f"  tracking RMSE median {np.median(trk):.2f} deg (max {max(trk):.2f})", file=file)
    cop = [1e3 * _num(r["min_cop_margin_m"]) for r in ok if r.get("fell") is not None]
    cop = [x for x in cop if math.isfinite(x)]
    if cop:
        fell = sum(bool(r["fell"]) for r in rows if r.get("fell") is not None)
        print(f"  MuJoCo: {fell} fell; CoP margin median {np.median(cop):.0f} mm", file=file)
    for r in rows:
        if not row_ok(r):
            print(f"  FAILED {row_line(r)}", file=file)
    print(f"  wrote {result.out}/summary.csv, summary.md, summary.png", file=file)
