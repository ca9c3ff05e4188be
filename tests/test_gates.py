"""One way in, one way out, named errors (docs/design.md, Bad input).

Inputs other than recordings go through ``dmt22._paths`` (regular files only, inside a root,
bounded); outputs through ``dmt22._atomic`` (random O_EXCL names, never through a link, a
FIFO or device written as a stream, never replaced); the CLI says "internal error" (exit 70)
for anything that is not a user's error.
"""

from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22 import _atomic, _paths
from dmt22.cli import main
from dmt22.errors import BadFileError, LimitError
from helpers import fifo_reader

# ------------------------------------------------------------------ one way out


def test_a_fifo_output_is_written_as_a_stream(tmp_path: Path) -> None:
    fifo = tmp_path / "out.npz"
    os.mkfifo(fifo)
    got: list[bytes] = []
    t = fifo_reader(fifo, got)
    for _ in range(200):  # wait for the reader to open its end
        try:
            with _atomic.atomic_output(fifo) as f:
                f.write(b"payload")
            break
        except BadFileError:
            threading.Event().wait(0.01)
    t.join(10)
    assert got == [b"payload"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still a FIFO, not replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.npz"]


def test_a_fifo_without_a_reader_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "out.bin"
    os.mkfifo(fifo)
    with pytest.raises(BadFileError, match="nobody reads"), _atomic.atomic_output(fifo) as f:
        f.write(b"x")
    with pytest.raises(BadFileError, match="nobody reads"), _atomic.atomic_path(fifo) as p:
        p.write_bytes(b"x")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_dev_null_is_written_to_not_replaced() -> None:
    with _atomic.atomic_output("/dev/null") as f:
        f.write(b"gone")
    with _atomic.atomic_path("/dev/null", ".gif") as p:
        p.write_bytes(b"gone too")
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)


def test_a_link_at_the_target_is_replaced_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"keep me")
    link = tmp_path / "out.bin"
    link.symlink_to(victim)
    with _atomic.atomic_output(link) as f:
        f.write(b"new")
    assert victim.read_bytes() == b"keep me"
    assert not link.is_symlink()
    assert link.read_bytes() == b"new"
    link.unlink()
    link.symlink_to(victim)
    with _atomic.atomic_path(link, ".rrd") as p:
        assert p.parent.parent == tmp_path
        assert stat.S_IMODE(os.stat(p.parent).st_mode) == 0o700  # a private folder
        p.write_bytes(b"by name")
    assert victim.read_bytes() == b"keep me"
    assert link.read_bytes() == b"by name"


def test_atomic_path_leaves_nothing_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "v.gif"

    def interrupted() -> None:
        with _atomic.atomic_path(target, ".gif") as p:
            p.write_bytes(b"half")
            raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        interrupted()
    with pytest.raises(BadFileError, match="left no file"), _atomic.atomic_path(target):
        pass
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["folder", "socket"])
def test_a_folder_or_socket_target_is_refused(tmp_path: Path, kind: str) -> None:
    import socket

    target = tmp_path / "out"
    if kind == "folder":
        target.mkdir()
    else:
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(target))
        s.close()
    with pytest.raises(BadFileError, match="not a file to write"), _atomic.atomic_output(target):
        pass


def test_synth_writes_corpus_json_not_through_a_link(tmp_path: Path) -> None:
    from dmt22 import synth

    victim = tmp_path / "victim.json"
    victim.write_text("{}")
    root = tmp_path / "c"
    root.mkdir()
    (root / "corpus.json").symlink_to(victim)
    synth.write_corpus(root, subjects=1, takes=1, duration_s=1.0, seed=0)
    assert victim.read_text() == "{}"
    assert not (root / "corpus.json").is_symlink()
    assert json.loads((root / "corpus.json").read_text())["recordings"]


def _recording(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    n = 3000
    ev = dmt22.Events(
        rng.integers(0, 240, n), rng.integers(0, 180, n), np.arange(n) * 300, rng.integers(0, 2, n)
    )
    path = tmp_path / "rec.aedat4"
    dmt22.io.write(path, ev)
    return path


def test_render_and_view_save_use_no_predictable_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from helpers import require

    require("imageio_ffmpeg", "dmt22[view]")
    require("rerun", "dmt22[view]")
    rec = _recording(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    # the names the writers used to take: links planted there must not be written through
    for name in (f".v.tmp-{os.getpid()}.gif", f"v.rrd.tmp-{os.getpid()}"):
        (out / name).symlink_to(victim)
    assert main(["render", str(rec), "-o", str(out / "v.gif"), "--no-filters"]) == 0
    assert main(["view", str(rec), "--save", str(out / "v.rrd"), "--no-filters"]) == 0
    assert victim.read_bytes() == b"keep"
    assert (out / "v.gif").read_bytes()[:6] == b"GIF89a"
    assert (out / "v.rrd").stat().st_size > 0
    names = sorted(p.name for p in out.iterdir() if not p.is_symlink())
    assert names == ["v.gif", "v.rrd"]  # no temporary file or folder left


def test_features_to_dev_null(tmp_path: Path) -> None:
    rec = _recording(tmp_path)
    assert main(["features", str(rec), "--kind", "roi", "-o", "/dev/null"]) == 0
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)


# ------------------------------------------------------------------ one way in


def test_inside_refuses_what_leads_out(tmp_path: Path) -> None:
    root = tmp_path / "root"
    root.mkdir()
    (root / "out").symlink_to(tmp_path)
    (root / "f.txt").write_text("x")
    assert _paths.inside(root, "f.txt") == root / "f.txt"
    for bad in ("../f.txt", "/etc/passwd", "out/f.txt", "", "a\\b", "a\x00b"):
        with pytest.raises(BadFileError):
            _paths.inside(root, bad)


@pytest.mark.parametrize("kind", ["fifo", "folder", "dev_zero"])
def test_open_input_refuses_what_is_not_a_file(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "f"
    if kind == "fifo":
        os.mkfifo(path)  # no writer: a blocking open would hang here
    elif kind == "folder":
        path.mkdir()
    else:
        path.symlink_to("/dev/zero")
    with pytest.raises(BadFileError, match="not a regular file"):
        _paths.read_input(path, 100)
    with pytest.raises(BadFileError, match="not a regular file"):
        _paths.load_npy(path)


def test_read_input_is_bounded(tmp_path: Path) -> None:
    path = tmp_path / "big.json"
    path.write_bytes(b"1" * 101)
    with pytest.raises(LimitError) as e:
        _paths.read_input(path, 100)
    assert (e.value.size, e.value.limit) == (101, 100)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x93NUMPY",
        b"\x93NUMPY\x01\x00v\x00{'descr': '<i8', 'fortran_order': False, 'shape': (1000,), }",
    ],
)
def test_load_npy_names_a_bad_file(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "a.npy"
    path.write_bytes(data)
    with pytest.raises(BadFileError) as e:
        _paths.load_npy(path)
    assert e.value.path == str(path)


def test_load_npy_equals_numpy(tmp_path: Path) -> None:
    for arr in (np.arange(10), np.zeros((0, 3), np.float32), np.asfortranarray(np.ones((3, 4)))):
        np.save(tmp_path / "a.npy", arr)
        for mmap in (False, True):
            got = _paths.load_npy(tmp_path / "a.npy", mmap=mmap)
            assert got.dtype == arr.dtype
            np.testing.assert_array_equal(got, np.load(tmp_path / "a.npy"))


def test_denoise_bench_refuses_corpus_entries_outside(tmp_path: Path) -> None:
    outside = tmp_path / "secret.npz"
    root = tmp_path / "corpus"
    root.mkdir()
    dmt22.io.write(outside, dmt22.Events([1], [1], [5], [1]))
    for bad in ("../secret.npz", str(outside)):
        manifest = {
            "recordings": [
                {
                    "subject": 1,
                    "take": 1,
                    "setup": "right",
                    "object": "o",
                    "path": bad,
                    "labels": "l.csv",
                }
            ]
        }
        (root / "corpus.json").write_text(json.dumps(manifest))
        assert main(["denoise-bench", str(root), "--out", str(tmp_path / "b"), "--no-figures"]) == 1


def test_a_corrupt_cache_entry_is_named(tmp_path: Path) -> None:
    from dmt22.learn.corpus import _read_entry

    entry = tmp_path / "k.steps"
    entry.mkdir()
    np.save(entry / "times.npy", np.arange(3, dtype=np.int64))
    np.save(entry / "features.npy", np.zeros((3, 2), np.float32))
    np.save(entry / "labels.npy", np.array([0, 1, 99], np.int8))  # 99: no such class
    with pytest.raises(BadFileError, match="labels outside"):
        _read_entry(entry, (2,))
    np.save(entry / "labels.npy", np.array([0, 1], np.int8))
    with pytest.raises(BadFileError, match="not 3 int8 labels"):
        _read_entry(entry, (2,))
    np.save(entry / "labels.npy", np.array([0, 1, 2], np.int8))
    times, labels = _read_entry(entry, (2,))
    assert times.tolist() == [0, 1, 2]
    assert labels.tolist() == [0, 1, 2]
    with pytest.raises(BadFileError, match="features of shape"):
        _read_entry(entry, (3,))
    (entry / "labels.npy").write_bytes(b"")
    with pytest.raises(BadFileError, match="not a readable npy"):
        _read_entry(entry, (2,))


# ------------------------------------------------------------------ named errors, exit 70


def test_a_bug_is_an_internal_error_not_a_user_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import dmt22.cli.info as info

    def broken(args: object, out: object) -> int:
        raise KeyError("a bug")

    monkeypatch.setattr(info, "run", broken)
    rec = _recording(tmp_path)
    assert main(["info", str(rec)]) == 70
    err = capsys.readouterr().err
    assert err.startswith("dmt22 info: internal error: KeyError")
    assert err.count("\n") == 1
    with pytest.raises(KeyError):
        main(["--debug", "info", str(rec)])
    # a plain ValueError is a bug too (user errors are dmt22.errors classes)
    monkeypatch.setattr(info, "run", lambda a, o: int("x"))
    assert main(["info", str(rec)]) == 70


def test_user_errors_exit_1_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path)
    for argv in (
        ["info", str(tmp_path / "missing.aedat")],
        ["info", str(tmp_path)],  # a folder
        ["features", str(rec), "--kind", "roi", "--max-bytes", "1"],
        ["evaluate", str(tmp_path)],
    ):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert ": error: " in err, err
    # an option's value out of its range is a usage error (argparse: exit 2, its one line)
    with pytest.raises(SystemExit) as stopped:
        main(["features", str(rec), "--kind", "roi", "--step-us", "0"])
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith("dmt22 features: error: argument --step-us"), err


@pytest.mark.parametrize("width", [2**40, -1, 9000, 1.5, float("inf")])
def test_user_sensor_sides_are_named_errors(width: object) -> None:
    from dmt22.features.accumulators import RoiAccumulator, TbrAccumulator
    from dmt22.filters.chain import FilterChain

    for make in (
        lambda: dmt22.Events([], [], [], [], width, 10),  # type: ignore[arg-type]
        lambda: FilterChain(width, 10),  # type: ignore[arg-type]
        lambda: TbrAccumulator(width, 10),  # type: ignore[arg-type]
        lambda: RoiAccumulator(width, 10),  # type: ignore[arg-type]
    ):
        with pytest.raises(LimitError if width in (2**40, 9000) else dmt22.errors.Dmt22Error):
            make()


@pytest.mark.parametrize("fmt", ["aedat2", "aedat4", "csv", "npz"])
def test_event_writers_write_a_fifo_as_a_stream(tmp_path: Path, fmt: str) -> None:
    ev = dmt22.Events([1, 2], [3, 4], [5, 9], [1, 0])
    fifo = tmp_path / "out.bin"
    os.mkfifo(fifo)
    for how in ("write", "writer"):
        got: list[bytes] = []
        t = fifo_reader(fifo, got)
        for _ in range(200):  # until the reader has its end open
            try:
                if how == "write":
                    dmt22.io.write(fifo, ev, format=fmt)
                else:
                    with dmt22.io.EventWriter(fifo, format=fmt) as w:
                        w.write(ev)
                break
            except BadFileError:
                threading.Event().wait(0.01)
        t.join(10)
        assert stat.S_ISFIFO(os.lstat(fifo).st_mode), how  # never replaced
        copy = tmp_path / f"copy.{'aedat' if fmt == 'aedat2' else fmt}"
        copy.write_bytes(got[0])
        back = dmt22.io.read(copy, format=fmt)
        np.testing.assert_array_equal(back.t, ev.t)
    assert sorted(p.name for p in tmp_path.iterdir()) == [copy.name, "out.bin"]


def test_an_npy_header_that_breaks_numpys_tokenizer_is_a_bad_file(tmp_path: Path) -> None:
    # found by tests/test_fuzz_hostile.py (numpy raised tokenize.TokenError), kept as an input
    # of the npy fuzz target too
    found = Path(__file__).parents[1] / "fuzz/python/corpus/npy/finding-edat24-tokenizer.npy"
    path = tmp_path / "rec.npy"
    path.write_bytes(found.read_bytes())
    with pytest.raises(BadFileError) as e:
        dmt22.io.read(path)
    assert e.value.path == str(path)
