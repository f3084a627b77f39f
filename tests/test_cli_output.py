"""All-or-nothing outputs and one writer at a time (``ripjax.cli.output``): the temporary sibling, the
swap into place, the lock, SIGKILL at the commit, a full disk, a read-only disk and PNG metadata."""

import errno
import json
import os
import subprocess
import sys
import textwrap
from contextlib import contextmanager

import numpy as np
import pytest
from PIL import Image

import ripjax.cli.output as output
from ripjax.cli import main
from ripjax.cli.output import FileLock, OutputFolder, WriteError, stamp_png
from ripjax.errors import InputError


def names(folder):
    return sorted(p.name for p in folder.iterdir())


RUN_JSON = '{"command": "ripjax sweep", "ripjax_version": "0"}'  # --force replaces only a ripjax output


def make(folder, **files):
    folder.mkdir(parents=True)
    for name, text in files.items():
        (folder / name).write_text(text)


def test_the_folder_appears_only_when_complete(tmp_path):
    s = tmp_path / "s"
    with OutputFolder(s) as out:
        out.path("a.csv").write_text("1")
        assert not s.exists() and out.tmp == tmp_path / f"s.tmp-{os.getpid()}" and out.tmp.is_dir()
        assert (tmp_path / "s.lock").read_text().strip() == str(os.getpid())
        out.path("b.png").write_text("2")
    assert names(s) == ["a.csv", "b.png"] and names(tmp_path) == ["s"]


@pytest.mark.parametrize("exc", [RuntimeError("a bug"), KeyboardInterrupt(), InputError("bad input")])
def test_a_failed_run_leaves_nothing(tmp_path, exc):
    s = tmp_path / "new" / "deeper" / "s"
    with pytest.raises(type(exc)):
        with OutputFolder(s) as out:
            out.path("half.csv").write_text("x")
            raise exc
    assert names(tmp_path) == []  # the folders it made for --out are gone again


def test_a_failed_write_names_the_file_and_keeps_the_old_folder(tmp_path):
    s = tmp_path / "s"
    make(s, **{"old.csv": "old", "run.json": RUN_JSON})
    with pytest.raises(WriteError) as info:
        with OutputFolder(s, force=True) as out:
            out.path("sweep.csv").write_text("partial")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as a full disk gives it: no file name
    assert str(info.value) == f"cannot write {s}/sweep.csv: No space left on device; --out {s} is unchanged"
    with pytest.raises(WriteError, match=f"cannot write {s}/fig.png: Input/output error"):
        with OutputFolder(s, force=True) as out:
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(out.tmp / "fig.png"))
    assert names(s) == ["old.csv", "run.json"] and names(tmp_path) == ["s"]


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "move-aside"])
def test_force_replaces_the_folder_as_a_whole(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    s = tmp_path / "s"
    make(s, **{"old.txt": "old", "run.json": RUN_JSON})
    with OutputFolder(s, force=True) as out:
        out.path("new.txt").write_text("new")
        assert names(s) == ["old.txt", "run.json"]  # untouched until the new one is complete
    assert names(s) == ["new.txt"] and names(tmp_path) == ["s"]


def test_an_empty_existing_folder_is_filled_without_force(tmp_path):
    s = tmp_path / "s"
    s.mkdir()
    with OutputFolder(s) as out:
        out.path("a").write_text("1")
    assert names(s) == ["a"]


def test_a_held_lock_refuses_a_second_writer(tmp_path):
    s = tmp_path / "s"
    lock = FileLock(tmp_path / "s.lock", s).acquire()
    try:
        with pytest.raises(InputError) as info:
            with OutputFolder(s):
                pass
        assert str(info.value) == (f"another ripjax command is writing to {s} "
                                   f"(lock {tmp_path}/s.lock held by pid {os.getpid()})")
        assert names(tmp_path) == ["s.lock"]  # the refused writer made nothing
    finally:
        lock.release()
    assert names(tmp_path) == []


def test_stale_temporary_folders_are_removed_by_the_next_writer(tmp_path):
    s = tmp_path / "s"
    make(s, **{"a": "1", "run.json": RUN_JSON})
    make(tmp_path / "s.tmp-99999999", **{"junk": "half"})
    make(tmp_path / "s.tmp-other", **{"user": "not ours"})  # not a pid: left alone
    with OutputFolder(s, force=True) as out:
        out.path("b").write_text("2")
    assert names(tmp_path) == ["s", "s.tmp-other"] and names(s) == ["b"]


_CHILD = textwrap.dedent("""
    import os, shutil, signal, sys
    import ripjax.cli.output as output

    def die(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGKILL)

    if sys.argv[2] == "after-exchange":
        shutil.rmtree = die  # killed right after the swap, before the old folder is deleted
    else:
        output._exchange = lambda a, b: False
        rename = os.rename

        def first_rename_then_die(a, b):
            rename(a, b)
            die()

        os.rename = first_rename_then_die  # killed after moving the old folder aside
    with output.OutputFolder(sys.argv[1], force=True) as out:
        out.path("new.txt").write_text("new")
        out.path("run.json").write_text('{"command": "ripjax sweep", "ripjax_version": "0"}')
""")


@contextmanager
def killed_at(point, s):
    res = subprocess.run([sys.executable, "-c", _CHILD, str(s), point], capture_output=True, text=True, timeout=120)
    assert res.returncode == -9, res.stderr
    yield


def test_sigkill_right_after_the_swap_leaves_the_new_folder(tmp_path):
    s = tmp_path / "s"
    make(s, **{"old.txt": "old", "run.json": RUN_JSON})
    with killed_at("after-exchange", s):
        if names(tmp_path) == ["s", "s.lock"]:
            pytest.skip("no renameat2(RENAME_EXCHANGE) here")
        assert names(s) == ["new.txt", "run.json"]
        stale = [n for n in names(tmp_path) if n.startswith("s.tmp-")]
        assert len(stale) == 1 and set(names(tmp_path)) == {"s", "s.lock", stale[0]}
    with OutputFolder(s, force=True) as out:
        out.path("c").write_text("3")
    assert names(tmp_path) == ["s"]


def test_sigkill_after_moving_the_old_folder_aside_is_undone_by_the_next_run(tmp_path):
    s = tmp_path / "s"
    make(s, **{"old.txt": "old", "run.json": RUN_JSON})
    with killed_at("move-aside", s):
        assert not s.exists() and any(n.startswith("s.old-") for n in names(tmp_path))
    with pytest.raises(InputError, match="already holds results"):  # the next run puts the old folder back
        with OutputFolder(s):
            pass
    assert names(tmp_path) == ["s"] and names(s) == ["old.txt", "run.json"]


# ----------------------------------------------------------------------------------------------
# real disks: a full one and a read-only one (tmpfs mounts; we run as root in CI)


@contextmanager
def tmpfs(path, options):
    path.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip() or res.returncode}")
    try:
        yield path
    finally:
        if subprocess.run(["umount", str(path)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.setenv("RIPJAX_CACHE_DIR", "off")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_full_disk_leaves_nothing_and_names_the_file(here, capsys):
    with tmpfs(here / "small", "size=200k") as small:
        # one start at the suite's fall horizon (test_first_day's compiled loop, issue 18): each 2001-row
        # trajectory file is over 200 kB by itself
        argv = ["simulate", "--poles", "C2", "--poles", "C1", "--x0", "0,0.7,0,0", "--t-final", "2", "--out",
                "small/s", "--quiet"]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("ripjax simulate: error: cannot write small/s/trajectory_")
        assert ".csv: No space left on device" in err[0]
        assert os.listdir(small) == []


def test_a_read_only_disk_is_refused_before_any_work(here, capsys):
    with tmpfs(here / "ro", "ro,size=64k"):
        assert main(["sweep", "--out", "ro/s", "--points", "3", "--t-final", "0.1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == ["ripjax sweep: error: --out ro/s: cannot write in ro (a read-only file system)"]


# ----------------------------------------------------------------------------------------------
# PNG metadata


def test_stamp_png_adds_text_and_keeps_the_pixels(tmp_path):
    path = tmp_path / "a.png"
    pixels = np.arange(48, dtype=np.uint8).reshape(4, 4, 3)
    Image.fromarray(pixels).save(path, pnginfo=None)
    meta = {"Source": "ripjax reproduce --out 'résultats ±'", "Comment": json.dumps({"t_final": 5.0}),
            "Title": "π ≈ 3.14"}
    stamp_png(path, meta)
    stamp_png(path, {"Source": "ripjax reproduce --out r"})  # the same key again: replaced, not repeated
    im = Image.open(path)
    im.load()
    assert im.info["Source"] == "ripjax reproduce --out r" and im.info["Title"] == "π ≈ 3.14"
    assert json.loads(im.info["Comment"]) == {"t_final": 5.0}
    np.testing.assert_array_equal(np.asarray(im), pixels)
    assert path.read_bytes().count(b"Source") == 1
