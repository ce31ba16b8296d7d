"""Never lose a user's file (issue #22): skporo replaces or deletes only files it wrote,
listed with their SHA-256 in the directory's manifest (``skporo-manifest.json``,
:func:`skporo.io.check_own_directory`). A folder holding anything else (a user's file, a
file added to an earlier output, an edited output file) is refused with one line naming
it, exit 2, before any solve; output folders get the user's umask."""

from __future__ import annotations

import json
import os
import stat

import pytest
from test_runfile import TINY, write

from skporo.cli import main as skporo_main
from skporo.io import MANIFEST, file_record

#: A tiny mms study: one level n = 2, two steps.
MMS = ["mms", "--levels", "2", "--dt", "1e-3", "--t-end", "2e-3", "--quiet"]


class Solved(BaseException):
    """Raised by a solve that must not happen (not caught by the CLI's handlers)."""


@pytest.fixture
def no_solve(monkeypatch):
    """Any solve fails the test: refusals must come before it."""
    from skporo.solver import Solver

    def run(*a, **kw):
        raise Solved("the solve started")

    monkeypatch.setattr(Solver, "run", run)


def run_cli(argv, capsys):
    code = skporo_main([str(a) for a in argv])
    return code, capsys.readouterr().err


def tree(d):
    """``{relative path: bytes}`` of every file under ``d``."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """A real output of the tiny run file (n = 2, two steps), kept as bytes."""
    base = tmp_path_factory.mktemp("previous")
    path = write(base, TINY)
    assert skporo_main(["run", str(path), "--output", str(base / "out"), "--quiet"]) == 0
    return path, tree(base / "out")


def restore(d, files):
    """Put the files of an earlier output at ``d``."""
    for rel, data in files.items():
        (d / rel).parent.mkdir(parents=True, exist_ok=True)
        (d / rel).write_bytes(data)


def test_folder_with_a_stray_summary_and_user_files_is_refused(tmp_path, capsys, no_solve):
    """The probe's case: a stray run summary beside a user's thesis and data folder."""
    out = tmp_path / "out"
    (out / "data").mkdir(parents=True)
    (out / "summary.json").write_text(json.dumps({"format": "skporo-run"}))
    (out / "thesis.tex").write_text("\\chapter{Results}")
    (out / "data" / "raw.csv").write_text("1,2\n")
    before = tree(out)
    code, err = run_cli(["run", write(tmp_path, TINY), "--output", out], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("skporo: error: "), err
    assert f"--output {str(out)!r}: holds 'data/', which skporo did not write; refusing to " \
           "replace it (move it, or choose another directory)" in err, err
    assert tree(out) == before


def test_user_file_beside_a_real_output_is_refused(tmp_path, capsys, previous, no_solve):
    path, files = previous
    out = tmp_path / "out"
    restore(out, files)
    (out / "thesis.tex").write_text("precious")
    code, err = run_cli(["run", path, "--output", out], capsys)
    assert code == 2
    assert "holds 'thesis.tex', which skporo did not write" in err, err
    assert (out / "thesis.tex").read_text() == "precious"
    assert tree(out) == files | {"thesis.tex": b"precious"}


def test_notes_added_to_an_earlier_output_are_refused(tmp_path, capsys, previous, no_solve):
    path, files = previous
    out = tmp_path / "out"
    restore(out, files)
    (out / "series" / "notes.txt").write_text("frame 2 looks odd")
    code, err = run_cli(["run", path, "--output", out], capsys)
    assert code == 2
    assert "holds 'series/notes.txt', which skporo did not write" in err, err
    assert (out / "series" / "notes.txt").read_text() == "frame 2 looks odd"


def test_edited_output_file_is_refused(tmp_path, capsys, previous, no_solve):
    path, files = previous
    out = tmp_path / "out"
    restore(out, files)
    edited = files["points_mid.csv"].replace(b"0.0", b"0.5", 1)
    assert edited != files["points_mid.csv"]
    (out / "points_mid.csv").write_bytes(edited)
    code, err = run_cli(["run", path, "--output", out], capsys)
    assert code == 2
    assert "holds 'points_mid.csv', which was changed after skporo wrote it" in err, err
    assert (out / "points_mid.csv").read_bytes() == edited


def test_a_file_added_during_the_solve_is_not_deleted(tmp_path, monkeypatch, previous):
    """Checked again just before the replacement: notes added to the earlier output while
    the solve ran."""
    from skporo.runfile import RunFileError, run_file
    from skporo.solver import Solver

    path, files = previous
    out = tmp_path / "out"
    restore(out, files)
    real = Solver.run

    def run_and_add(self, *a, **kw):
        res = real(self, *a, **kw)
        (out / "draft.txt").write_text("written during the solve")
        return res

    monkeypatch.setattr(Solver, "run", run_and_add)
    with pytest.raises(RunFileError, match="holds 'draft.txt', which skporo did not write"):
        run_file(path, quiet=True, output=out)
    assert tree(out) == files | {"draft.txt": b"written during the solve"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]   # no temporary left


def test_rerun_over_an_untouched_output_replaces_it(tmp_path, capsys, previous):
    """An unchanged earlier output is replaced; the new manifest lists every file written
    with its size and SHA-256; the folders have the user's umask (not mkdtemp's 0700)."""
    path, files = previous
    out = tmp_path / "out"
    restore(out, files)
    (out / "line_gone.csv").write_bytes(b"t,p\n")   # an output of an earlier variant ...
    man = json.loads((out / MANIFEST).read_text())
    man["files"]["line_gone.csv"] = file_record(out / "line_gone.csv")   # ... listed
    (out / MANIFEST).write_text(json.dumps(man))
    old = os.umask(0o022)
    try:
        code, err = run_cli(["run", path, "--output", out, "--quiet"], capsys)
    finally:
        os.umask(old)
    assert code == 0, err
    assert not (out / "line_gone.csv").exists()
    man = json.loads((out / MANIFEST).read_text())
    on_disk = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} - {MANIFEST}
    assert set(man["files"]) == on_disk
    for rel, rec in man["files"].items():
        assert {k: rec[k] for k in ("size", "sha256")} == file_record(out / rel), rel
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    assert stat.S_IMODE((out / "series").stat().st_mode) == 0o755


@pytest.mark.parametrize("umask", [0o022, 0o002])
def test_output_folders_follow_the_umask(tmp_path, umask):
    from skporo.runfile import run_file

    old = os.umask(umask)
    try:
        run_file(write(tmp_path, TINY), quiet=True, output=tmp_path / "out")
    finally:
        os.umask(old)
    for d in (tmp_path / "out", tmp_path / "out" / "series"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~umask, d


# -- --vtu and --series ---------------------------------------------------------------------
def test_vtu_over_a_foreign_file_is_refused_before_the_solve(tmp_path, capsys, no_solve):
    vtu = tmp_path / "vtu"
    vtu.mkdir()
    (vtu / "cjg-two-squares_n2_0000.vtu").write_text("my own frame")
    code, err = run_cli(MMS + ["--vtu", vtu], capsys)
    assert code == 2
    assert err.count("\n") == 1, err
    assert f"VTU directory {str(vtu)!r}: holds 'cjg-two-squares_n2_0000.vtu', which skporo " \
           "did not write; refusing to overwrite it" in err, err
    assert (vtu / "cjg-two-squares_n2_0000.vtu").read_text() == "my own frame"


def test_series_into_a_taken_folder_is_refused_before_the_solve(tmp_path, capsys, no_solve):
    taken = tmp_path / "series" / "cjg-two-squares_n2"
    taken.mkdir(parents=True)
    (taken / "notes.txt").write_text("mine")
    code, err = run_cli(MMS + ["--series", tmp_path / "series"], capsys)
    assert code == 2
    assert err.count("\n") == 1, err
    assert f"series directory {str(taken)!r}: holds 'notes.txt', which skporo did not " \
           "write" in err, err
    assert (taken / "notes.txt").read_text() == "mine"


@pytest.fixture(scope="module")
def tiny_result(tmp_path_factory):
    """The tiny run file's result (three stored times)."""
    from skporo.runfile import run_file

    base = tmp_path_factory.mktemp("tiny")
    res = run_file(write(base, TINY), quiet=True, output=base / "out")
    assert len(res.states) == 3
    return res


def _snapshots(res, indices):
    """A copy of ``res`` with its snapshots ``indices``, in that order."""
    from skporo.post.results import Result

    out = Result(res.space)
    for i in indices:
        out.add(res.times[i], res.states[i], res.solid_velocities[i])
    return out


def test_vtu_rewrite_leaves_no_stale_frames(tmp_path, tiny_result):
    """Writing a prefix again replaces its earlier frames (listed in the manifest): the
    frames beyond the new count are removed; another prefix's files and a user's file
    beside them stay; an edited frame of the prefix is refused."""
    from skporo.post.output import write_vtu

    solver, d = tiny_result.space, tmp_path / "vtu"
    d.mkdir()
    (d / "README.txt").write_text("my notes on these frames")
    write_vtu(solver, tiny_result, d, prefix="a")
    write_vtu(solver, _snapshots(tiny_result, [0]), d, prefix="b")
    assert sorted(p.name for p in d.iterdir()) == [
        "README.txt", "a_0000.vtu", "a_0001.vtu", "a_0002.vtu", "b_0000.vtu", MANIFEST]
    write_vtu(solver, _snapshots(tiny_result, [0]), d, prefix="a")
    assert sorted(p.name for p in d.iterdir()) == [
        "README.txt", "a_0000.vtu", "b_0000.vtu", MANIFEST]
    man = json.loads((d / MANIFEST).read_text())
    assert sorted(man["files"]) == ["a_0000.vtu", "b_0000.vtu"]
    assert (d / "README.txt").read_text() == "my notes on these frames"
    (d / "a_0000.vtu").write_bytes(b"edited")
    with pytest.raises(FileExistsError, match="'a_0000.vtu', which was changed after"):
        write_vtu(solver, tiny_result, d, prefix="a")
    assert (d / "a_0000.vtu").read_bytes() == b"edited"
    write_vtu(solver, tiny_result, d, prefix="b")   # another prefix: written beside


def test_vtu_write_interrupted_half_way_leaves_a_usable_directory(tmp_path, tiny_result,
                                                                 monkeypatch):
    """A frame rewritten, then the write stops: the manifest vouches for the new frame
    (announced before it was written) and the old ones, so the next write goes ahead."""
    from skporo.post import output
    from skporo.post.output import write_vtu

    solver, d = tiny_result.space, tmp_path / "vtu"
    write_vtu(solver, _snapshots(tiny_result, [0, 1]), d, prefix="a")
    real, calls = output.atomic_write_bytes, []

    def stop_after_one(path, data):
        if calls:
            raise KeyboardInterrupt
        calls.append(path)
        real(path, data)

    monkeypatch.setattr(output, "atomic_write_bytes", stop_after_one)
    with pytest.raises(KeyboardInterrupt):
        write_vtu(solver, _snapshots(tiny_result, [2, 1]), d, prefix="a")
    monkeypatch.setattr(output, "atomic_write_bytes", real)
    assert calls == [d / "a_0000.vtu"]   # rewritten, a_0001.vtu not yet
    assert len(write_vtu(solver, tiny_result, d, prefix="a")) == 3
    man = json.loads((d / MANIFEST).read_text())["files"]
    assert {k: {"size": r["size"], "sha256": r["sha256"]} for k, r in man.items()} == {
        f"a_000{i}.vtu": file_record(d / f"a_000{i}.vtu") for i in range(3)}


def test_series_holding_a_user_file_is_refused(tmp_path, tiny_result):
    """A series skporo wrote, then a user's file in it: not replaced."""
    from skporo.post.series import write_series

    target = tmp_path / "s"
    write_series(tiny_result, target, fields=["p"])
    write_series(tiny_result, target, fields=["u_s"])   # its own series: replaced
    (target / "frames" / "keep.png").write_bytes(b"figure")
    with pytest.raises(FileExistsError, match="holds 'frames/keep.png', which skporo did not"):
        write_series(tiny_result, target, fields=["p"])
    assert (target / "frames" / "keep.png").read_bytes() == b"figure"


def test_symlink_and_bad_manifest_are_refused(tmp_path):
    from skporo.io import check_own_directory, write_manifest

    d = tmp_path / "out"
    d.mkdir()
    (d / "a.csv").write_text("1\n")
    write_manifest(d, "run")
    assert set(check_own_directory(d)["files"]) == {"a.csv"}
    (d / "link").symlink_to(tmp_path)
    with pytest.raises(FileExistsError, match="holds 'link', which skporo did not write"):
        check_own_directory(d)
    (d / "link").unlink()
    (d / MANIFEST).write_text("{not json")
    with pytest.raises(FileExistsError, match="holds 'skporo-manifest.json', which is not a "
                       "manifest skporo wrote"):
        check_own_directory(d)


def test_own_problem_figure_is_listed_so_a_rerun_may_replace_it(tmp_path):
    """The example script saves its figure into the run's output directory: it is added
    to the manifest, so the directory still holds only files skporo wrote."""
    from skporo.examples.own_problem_figure import main
    from skporo.io import check_own_directory

    d = tmp_path / "run"
    figure = main(["--quick", "--quiet", "--output", str(d)])
    man = check_own_directory(d)
    assert {k: man["files"]["own_problem.png"][k] for k in ("size", "sha256")} \
        == file_record(figure)
