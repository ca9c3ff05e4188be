"""HDF5 events in the DSEC / tonic / E-RAFT layout: files written by h5py itself (the
independent writer), read whole and in chunks, event for event; sizes, offsets, bad files."""

from __future__ import annotations

from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.cli import main
from dmt22.io import h5 as io_h5
from helpers import require

h5py = require("h5py", "dmt22[h5]")


def columns(n: int, seed: int = 0, w: int = 640, h: int = 480) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "x": rng.integers(0, w, n).astype(np.uint16),
        "y": rng.integers(0, h, n).astype(np.uint16),
        "t": np.sort(rng.integers(0, 3_000_000, n)).astype(np.uint32),
        "p": rng.integers(0, 2, n).astype(np.uint8),
    }


def write_dsec(
    path: Path,
    c: dict[str, np.ndarray],
    *,
    t_offset: int | None = 1_000_000_000,
    ms_to_idx: bool = True,
    attrs: dict[str, object] | None = None,
    **kw: object,
) -> Path:
    with h5py.File(path, "w", **kw) as f:
        g = f.create_group("events")
        for k, v in c.items():
            g.create_dataset(k, data=v, compression="gzip", chunks=True)
        if t_offset is not None:
            f.create_dataset("t_offset", data=np.int64(t_offset))
        if ms_to_idx:
            ms = np.arange(int(c["t"][-1]) // 1000 + 2) * 1000 if len(c["t"]) else np.zeros(1)
            f.create_dataset("ms_to_idx", data=np.searchsorted(c["t"], ms).astype(np.uint64))
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
    return path


def test_reads_event_for_event(tmp_path: Path) -> None:
    c = columns(100_000)
    path = write_dsec(tmp_path / "d.h5", c, attrs={"width": 640, "height": 480})
    assert dmt22.io.detect_format(path) == "hdf5"
    ev = dmt22.io.read(path)
    assert ev.sensor == (640, 480)
    assert np.array_equal(ev.x, c["x"])
    assert np.array_equal(ev.y, c["y"])
    assert np.array_equal(ev.t, c["t"].astype(np.int64) + 1_000_000_000)
    assert np.array_equal(ev.p, c["p"] == 1)


@pytest.mark.parametrize("ms_to_idx", [True, False])
@pytest.mark.parametrize(("step_us", "chunk_events"), [(30_000, None), (7_300, 500), (None, 777)])
def test_chunks_match_slicing_the_whole(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    ms_to_idx: bool,
    step_us: int | None,
    chunk_events: int | None,
) -> None:
    monkeypatch.setattr(io_h5, "BLOCK", 1_000)  # many blocks: the block edges are exercised
    c = columns(20_000, seed=1)
    c["t"][5000:5100] = c["t"][5000]  # a run of equal timestamps across a block edge
    c["t"] = np.sort(c["t"])
    path = write_dsec(
        tmp_path / "c.hdf5", c, ms_to_idx=ms_to_idx, attrs={"sensor_size": (640, 480, 2)}
    )
    whole = dmt22.io.read(path)
    # the reference: the npz path, which slices the whole array in memory
    ref_path = tmp_path / "c.npz"
    dmt22.io.write(ref_path, whole)
    ref = list(dmt22.io.iter_chunks(ref_path, step_us=step_us, chunk_events=chunk_events))
    got = list(dmt22.io.iter_chunks(path, step_us=step_us, chunk_events=chunk_events))
    assert [len(g) for g in got] == [len(r) for r in ref]
    for g, r in zip(got, ref, strict=False):
        assert np.array_equal(g.t, r.t)
        assert np.array_equal(g.x, r.x)


def test_sensor_from_user_or_error(tmp_path: Path) -> None:
    path = write_dsec(tmp_path / "n.h5", columns(100), t_offset=None)
    with pytest.raises(ValueError, match=r"n.h5: the file has no sensor size.*give width="):
        dmt22.io.read(path)
    ev = dmt22.io.read(path, width=640, height=480)
    assert ev.sensor == (640, 480)
    info = dmt22.io.info(path, width=640, height=480)
    assert (info["format"], info["events"], info["sensor"]) == ("hdf5", 100, (640, 480))
    with pytest.raises(ValueError, match=r"events/x\[\d+\] = \d+ is outside the 100 x 100"):
        dmt22.io.read(path, width=100, height=100)


def test_user_block_and_extension_hint(tmp_path: Path) -> None:
    path = write_dsec(
        tmp_path / "u.bin", columns(10), attrs={"width": 640, "height": 480}, userblock_size=512
    )
    assert dmt22.io.detect_format(path) == "hdf5"
    fake = tmp_path / "fake.h5"
    fake.write_bytes(b"not hdf5 at all")
    with pytest.raises(ValueError, match="no HDF5 signature"):
        dmt22.io.read(fake)


def test_bad_layouts(tmp_path: Path) -> None:
    path = tmp_path / "b.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("xs", data=np.zeros(3))
    with pytest.raises(ValueError, match=r"no group 'events'.*\['xs'\]"):
        dmt22.io.read(path)
    c = columns(50)
    c["t"][30] = 0
    path = write_dsec(tmp_path / "back.h5", c, t_offset=None, attrs={"width": 640, "height": 480})
    with pytest.raises(ValueError, match=r"events/t decreases at index 30"):
        dmt22.io.read(path)
    c = columns(50)
    c["p"] = c["p"][:40]
    path = write_dsec(tmp_path / "len.h5", c, attrs={"width": 640, "height": 480})
    with pytest.raises(ValueError, match="differ in length"):
        dmt22.io.read(path)


def test_a_length_the_file_does_not_store_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "huge.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        for k in "xytp":  # chunked, nothing written: every chunk reads as the fill value
            g.create_dataset(k, shape=(10**12,), dtype=np.uint16, chunks=(1 << 16,))
        f.attrs["width"], f.attrs["height"] = 640, 480
    assert path.stat().st_size < 100_000
    with pytest.raises(ValueError, match=r"events/x claims 1000000000000 events but stores only 0"):
        dmt22.io.read(path)


def test_a_missing_filter_names_the_plugin(tmp_path: Path) -> None:
    # write with LZF (filter 32000, built into h5py), then rewrite the filter id in the
    # pipeline message to 36559, Prophesee's ECF codec, which h5py does not have
    path = tmp_path / "ecf.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        for k, v in columns(1000).items():
            g.create_dataset(k, data=v, compression="lzf", chunks=(256,))
        f.attrs["width"], f.attrs["height"] = 640, 480
    raw = bytearray(path.read_bytes())
    # a filter description: u16 id, u16 name length (8), u16 flags, u16 values, then the name
    lzf = (32000).to_bytes(2, "little") + (8).to_bytes(2, "little")
    hits = 0
    while (i := raw.find(b"lzf\x00")) >= 0:
        assert raw[i - 8 : i - 4] == lzf
        raw[i - 8 : i - 6] = (36559).to_bytes(2, "little")
        raw[i : i + 3] = b"ecf"
        hits += 1
    assert hits == 4
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"HDF5 filter 36559.*Prophesee's ECF codec.*hdf5_ecf"):
        dmt22.io.read(path)


def test_cli_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_dsec(tmp_path / "i.h5", columns(1234), attrs={"width": 640, "height": 480})
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "hdf5" in out
    assert "1234" in out.replace(",", "")


# -- files that point elsewhere, values that wrap, sizes that lie ---------------------------------


def _plain(path: Path, n: int = 50) -> dict[str, np.ndarray]:
    c = columns(n)
    write_dsec(path, c, t_offset=None, ms_to_idx=False, attrs={"width": 640, "height": 480})
    return c


def test_members_in_other_files_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.h5"
    _plain(other)
    raw = tmp_path / "raw.bin"
    raw.write_bytes(bytes(100))
    cases = {
        "link": lambda g: g.__setitem__("x", h5py.ExternalLink(str(other), "events/x")),
        "soft": lambda g: g.__setitem__("x", h5py.SoftLink("/elsewhere/x")),
        "external": lambda g: g.create_dataset(
            "x", shape=(50,), dtype=np.uint16, external=[(str(raw), 0, 100)]
        ),
        "virtual": lambda g: g.create_virtual_dataset(
            "x", _layout(h5py.VirtualSource(str(other), "events/x", shape=(50,)))
        ),
    }
    for name, make_x in cases.items():
        path = tmp_path / f"{name}.h5"
        c = columns(50)
        with h5py.File(path, "w") as f:
            g = f.create_group("events")
            make_x(g)
            for k in "ytp":
                g[k] = c[k]
            f.attrs["width"], f.attrs["height"] = 640, 480
        with pytest.raises(dmt22.errors.BadFileError, match=r"events/x is (a|a soft) ") as e:
            dmt22.io.read(path)
        assert e.value.path == str(path), name


def _layout(src: object) -> object:
    layout = h5py.VirtualLayout(shape=(50,), dtype=np.uint16)
    layout[:] = src
    return layout


def test_external_events_group_is_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.h5"
    _plain(other)
    path = tmp_path / "a.h5"
    with h5py.File(path, "w") as f:
        f["events"] = h5py.ExternalLink(str(other), "events")
    with pytest.raises(dmt22.errors.BadFileError, match="a link to another file"):
        dmt22.io.read(path)


@pytest.mark.parametrize("offset", [2**62, -(2**62), 2**63 - 1])
def test_a_t_offset_that_would_wrap_is_refused(tmp_path: Path, offset: int) -> None:
    path = write_dsec(
        tmp_path / "o.h5", columns(20), t_offset=offset, attrs={"width": 640, "height": 480}
    )
    with pytest.raises(dmt22.errors.BadFileError, match="t_offset"):
        dmt22.io.read(path)


def test_uint64_times_that_would_wrap_are_refused(tmp_path: Path) -> None:
    c = columns(20)
    c["t"] = c["t"].astype(np.uint64)
    c["t"][-1] = 2**63 + 5  # int64 would make it negative
    path = write_dsec(
        tmp_path / "u.h5", c, t_offset=None, ms_to_idx=False, attrs={"width": 640, "height": 480}
    )
    with pytest.raises(dmt22.errors.BadFileError, match=r"events/t\[19\]"):
        dmt22.io.read(path)
    with pytest.raises(dmt22.errors.BadFileError, match=r"events/t\[19\]"):
        list(dmt22.io.iter_chunks(path, chunk_events=7))


@pytest.mark.parametrize(
    ("side", "error"),
    [(0, "BadFileError"), (-1, "BadFileError"), (100_000, "LimitError"), (1.5, "BadFileError")],
)
def test_sensor_attributes_are_checked(tmp_path: Path, side: object, error: str) -> None:
    path = write_dsec(tmp_path / "s.h5", columns(20), attrs={"width": side, "height": 480})
    with pytest.raises(getattr(dmt22.errors, error)):
        dmt22.io.read(path)
    # the same value given as an argument is the caller's error, not the file's
    given = error if error == "LimitError" else "Dmt22Error"
    with pytest.raises(getattr(dmt22.errors, given), match="width"):
        dmt22.io.read(write_dsec(tmp_path / "z.h5", columns(20)), width=side, height=480)  # type: ignore[arg-type]


def test_a_lying_ms_to_idx_changes_nothing_and_stays_cheap(tmp_path: Path) -> None:
    c = columns(200_000)
    path = tmp_path / "lie.h5"
    write_dsec(path, c, ms_to_idx=False, attrs={"width": 640, "height": 480})
    with h5py.File(path, "a") as f:  # every millisecond "starts" at event 0
        f.create_dataset("ms_to_idx", data=np.zeros(4000, np.uint64))
    calls = 0
    real = io_h5.Source.read_range

    def counting(self: io_h5.Source, start: int, stop: int) -> dmt22.Events:
        nonlocal calls
        calls += 1
        return real(self, start, stop)

    io_h5.Source.read_range = counting  # type: ignore[method-assign]
    try:
        chunks = list(dmt22.io.iter_chunks(path, step_us=1_000_000))
    finally:
        io_h5.Source.read_range = real  # type: ignore[method-assign]
    whole = dmt22.io.read(path)
    assert np.array_equal(np.concatenate([ch.t for ch in chunks]), whole.t)
    assert len(chunks) == 3
    # at least MIN_READ events a read, whatever the index says (not one event a read)
    assert calls <= len(c["t"]) // io_h5.MIN_READ + len(chunks) + 1
