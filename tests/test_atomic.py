"""casretarget.base.atomic on its own: file and folder replacement, refusal rules, jsonable.

Fast unit tests (no solve), also the test set of ``tools/mutation.py`` for this module; the
pipeline-level atomicity tests are in test_outputs.py.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from casretarget.base import atomic
from casretarget.base.errors import ConfigError


class Boom(RuntimeError):
    pass


def tree(d: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(d.iterdir())}


def hidden(parent: Path) -> list[str]:
    return sorted(f.name for f in parent.iterdir() if f.name.startswith("."))


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# --- atomic_write_text


def test_atomic_write_text_creates_and_replaces(tmp_path):
    path = tmp_path / "a.json"
    atomic.atomic_write_text(path, "first")
    assert path.read_text() == "first"
    atomic.atomic_write_text(str(path), "second")  # str paths too
    assert path.read_text() == "second" and os.listdir(tmp_path) == ["a.json"]


def test_atomic_write_text_failure_keeps_old_and_cleans_up(tmp_path, monkeypatch):
    path = tmp_path / "a.json"
    path.write_text("old")
    real = Path.write_text

    def torn(self, data, *args, **kwargs):
        real(self, data[:2])
        raise Boom("disk full")

    monkeypatch.setattr(Path, "write_text", torn)
    with pytest.raises(Boom):
        atomic.atomic_write_text(path, "new content")
    monkeypatch.undo()
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["a.json"]


def test_atomic_write_text_temporary_is_a_hidden_sibling(tmp_path, monkeypatch):
    seen = []
    real = Path.replace

    def spy(self, target):
        seen.append((Path(self), Path(target)))
        return real(self, target)

    monkeypatch.setattr(Path, "replace", spy)
    atomic.atomic_write_text(tmp_path / "r.json", "x")
    ((src, dst),) = seen
    assert dst == tmp_path / "r.json" and src.parent == tmp_path
    assert src.name.startswith(".r.json.") and src.name.endswith(".tmp")


# --- check_replaceable


def test_check_replaceable_rules(tmp_path):
    atomic.check_replaceable(tmp_path / "missing")  # nothing there: fine
    empty = tmp_path / "empty"
    empty.mkdir()
    atomic.check_replaceable(empty)  # empty folder: fine
    ours = tmp_path / "ours"
    ours.mkdir()
    (ours / "report.json").write_text("{}")
    (ours / "other.csv").write_text("")
    atomic.check_replaceable(ours)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="without report.json, so not a casretarget result"):
        atomic.check_replaceable(foreign)
    with pytest.raises(ConfigError, match=r"without cache\.json"):
        atomic.check_replaceable(ours, marker="cache.json")
    (foreign / "cache.json").write_text("{}")
    atomic.check_replaceable(foreign, marker="cache.json")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match=r"file exists and is not a folder"):
        atomic.check_replaceable(tmp_path / "file")
    (foreign / "report.json").mkdir()  # a folder named like the marker is no marker
    with pytest.raises(ConfigError, match="refusing to replace"):
        atomic.check_replaceable(foreign)


def test_check_replaceable_names_the_absolute_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("x").mkdir()
    Path("x/a").write_text("")
    with pytest.raises(ConfigError) as e:
        atomic.check_replaceable("x")
    assert str(e.value).startswith(f"output {tmp_path / 'x'} is a non-empty folder")


# --- replace_dir


def test_replace_dir_new_target_and_parents(tmp_path):
    out = tmp_path / "deep" / "er" / "res"
    with atomic.replace_dir(out) as tmp:
        assert tmp.parent == out.parent and tmp.name.startswith(".res.")
        assert tmp.name.endswith(".tmp") and tmp.is_dir()
        (tmp / "report.json").write_text("1")
    assert tree(out) == {"report.json": b"1"} and hidden(out.parent) == []


def test_replace_dir_replaces_the_whole_folder(tmp_path):
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
        (tmp / "stale.rrd").write_text("old run")
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("2")
    assert tree(out) == {"report.json": b"2"} and hidden(tmp_path) == []


def test_replace_dir_error_leaves_target_and_no_temporaries(tmp_path):
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
    for exc in (Boom, KeyboardInterrupt):
        with pytest.raises(exc), atomic.replace_dir(out) as tmp:
            (tmp / "report.json").write_text("2")
            raise exc("stop")
        assert tree(out) == {"report.json": b"1"} and hidden(tmp_path) == []
    with pytest.raises(Boom), atomic.replace_dir(tmp_path / "new") as tmp:
        raise Boom("before anything")
    assert sorted(os.listdir(tmp_path)) == ["res"]


def test_replace_dir_refuses_foreign_folder_before_yielding(tmp_path):
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    entered = []
    with pytest.raises(ConfigError, match="refusing to replace"):
        with atomic.replace_dir(foreign):
            entered.append(True)
    assert entered == [] and tree(foreign) == {"notes.txt": b"mine"}
    assert hidden(tmp_path) == []


def test_replace_dir_folder_mode_follows_the_umask(tmp_path):
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~_umask()


def test_replace_dir_relative_and_dot_targets(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with atomic.replace_dir("rel") as tmp:
        assert tmp.is_absolute()
        (tmp / "report.json").write_text("r")
    assert (tmp_path / "rel" / "report.json").read_text() == "r"
    monkeypatch.chdir(tmp_path / "rel")
    with atomic.replace_dir(".") as tmp:  # "." is replaced by name, from its parent
        assert tmp.parent == tmp_path and tmp.name.startswith(".rel.")
        (tmp / "report.json").write_text("dot")
    assert (tmp_path / "rel" / "report.json").read_text() == "dot"


def test_swap_moves_old_aside_and_deletes_it_after(tmp_path, monkeypatch):
    """Rename order: old -> .<name>.<id>.old, new -> name, then the old copy is deleted."""
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
    calls = []
    real = os.rename

    def spy(src, dst):
        calls.append((Path(src), Path(dst), tree(Path(src))))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "rename", spy)
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("2")
    (s1, d1, c1), (s2, d2, c2) = calls
    assert s1 == out and d1.parent == tmp_path and d1.name.startswith(".res.")
    assert d1.name.endswith(".old") and c1 == {"report.json": b"1"}
    assert s2.name.endswith(".tmp") and d2 == out and c2 == {"report.json": b"2"}
    assert not d1.exists() and hidden(tmp_path) == []


def test_swap_failure_puts_the_old_result_back(tmp_path, monkeypatch):
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
    real = os.rename

    def fails_second(src, dst):
        if Path(src).name.endswith(".tmp"):
            raise OSError("cross-device link")
        real(src, dst)

    monkeypatch.setattr(atomic.os, "rename", fails_second)
    with pytest.raises(OSError, match="cross-device"), atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("2")
    assert tree(out) == {"report.json": b"1"} and hidden(tmp_path) == []


def test_swap_into_a_missing_target_is_one_rename(tmp_path, monkeypatch):
    calls = []
    real = os.rename

    def spy(src, dst):
        calls.append((src, dst))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "rename", spy)
    with atomic.replace_dir(tmp_path / "res") as tmp:
        (tmp / "report.json").write_text("1")
    assert len(calls) == 1 and Path(calls[0][1]) == tmp_path / "res"


# --- jsonable


def test_jsonable_converts_numpy_and_non_finite():
    x = {
        1: np.float64(1.5),
        "i": np.int32(-3),
        "b": np.bool_(True),
        "arr": np.array([[1.0, np.nan], [np.inf, -2.0]]),
        "t": (np.float32(0.25), [np.int64(7), float("-inf")]),
        "s": "text",
        "n": None,
        "f": 2.0,
        "nan": float("nan"),
    }
    y = atomic.jsonable(x)
    assert y == {
        "1": 1.5,
        "i": -3,
        "b": True,
        "arr": [[1.0, None], [None, -2.0]],
        "t": [0.25, [7, None]],
        "s": "text",
        "n": None,
        "f": 2.0,
        "nan": None,
    }
    assert type(y["i"]) is int and type(y["b"]) is bool and type(y["1"]) is float
    assert type(y["t"][1][0]) is int
    text = json.dumps(y, allow_nan=False)  # strict JSON: no NaN/Infinity tokens
    assert json.loads(text) == y
    assert atomic.jsonable(np.float64(math.pi)) == math.pi
    assert atomic.jsonable([np.bool_(False)]) == [False]


def test_atomic_write_text_error_before_the_temporary_exists_is_the_one_raised(
    tmp_path, monkeypatch
):
    """A write that fails before creating the temporary (full disk, no permission) raises
    that error, not a FileNotFoundError from the clean-up."""

    def refuses(self, data, *args, **kwargs):
        raise Boom("no space left on device")

    monkeypatch.setattr(Path, "write_text", refuses)
    with pytest.raises(Boom, match="no space"):
        atomic.atomic_write_text(tmp_path / "r.json", "x")
    assert os.listdir(tmp_path) == []


def test_swap_succeeds_when_the_old_copy_cannot_be_deleted(tmp_path, monkeypatch):
    """Deleting the set-aside previous result is best effort: the new result is in place, so
    a failure there must not turn a finished run into an error (the .old folder stays)."""
    out = tmp_path / "res"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
    real_unlink = os.unlink

    def stuck(path, *args, **kwargs):
        if kwargs.get("dir_fd") is not None or ".old" in str(path):
            raise PermissionError("busy")
        real_unlink(path, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", stuck)
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("2")
    monkeypatch.undo()
    assert tree(out) == {"report.json": b"2"}
    (old,) = [d for d in tmp_path.iterdir() if d.name.endswith(".old")]
    assert tree(old) == {"report.json": b"1"}
