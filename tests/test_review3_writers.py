"""Regressions of review 3 (writers): a writer refuses what its own reader would refuse.

As docs/robustness.md promises: no silently wrong result. A writer refuses, with a
dmt22.errors class naming what is wrong, whatever its reader would refuse or read back as
something else, and the sensor goes from input to output on every path: the CSV and npy event
writers (sensor size), every event writer after the columns were changed in place, ``extra=``,
``features.mirror``, label files and the model class names that go into them, and the jAER
datagrams of ``dmt22 replay``.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22 import _core
from dmt22.cli import main
from dmt22.errors import BadEventsError, BadModelError, Dmt22Error
from dmt22.labels import Segment, class_names_problem, read_labels, write_labels
from dmt22.run.infer import Classifier
from dmt22.run.live import replay_udp
from helpers import edat24_path, require


def _events(width: int = 240, height: int = 180, n: int = 500) -> dmt22.Events:
    """`n` events spread over a `width` x `height` sensor, 10 us apart from 0 us."""
    i = np.arange(n)
    return dmt22.Events(i * 7 % width, i * 3 % height, i * 10, i % 2, width, height)


def _udp_port() -> tuple[socket.socket, int]:
    """A bound UDP socket on localhost (receives nothing we check) and its port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock, sock.getsockname()[1]


# ---------------------------------------------------------------- 06: the sensor size


@pytest.mark.parametrize("size", [(346, 260), (100, 50), (1, 1), (8192, 3)])
def test_csv_keeps_the_sensor_size(tmp_path: Path, size: tuple[int, int]) -> None:
    e = _events(*size)
    path = tmp_path / "e.csv"
    dmt22.io.write(path, e)  # before: read back as 240 x 180 (or not at all)
    assert path.read_text().startswith(f"t,x@{size[0]},y@{size[1]},p\n")
    assert dmt22.io.read(path).equals(e)
    with dmt22.io.EventWriter(tmp_path / "s.csv", width=size[0], height=size[1]) as w:
        w.write(e[:100])
        w.write(e[100:])
    assert dmt22.io.read(tmp_path / "s.csv").equals(e)
    old = tmp_path / "old.csv"  # a header without a size still reads as DAVIS240C
    old.write_text("t,x,y,p\n5,1,2,1\n")
    assert dmt22.io.read(old).sensor == (240, 180)


@pytest.mark.parametrize("size", [(346, 260), (100, 50)])
def test_npy_refuses_a_sensor_it_cannot_hold(tmp_path: Path, size: tuple[int, int]) -> None:
    e = _events(*size)
    path = tmp_path / "e.npy"
    with pytest.raises(Dmt22Error, match=r"holds no sensor size.*write \.npz"):
        dmt22.io.write(path, e)
    with pytest.raises(Dmt22Error, match=r"holds no sensor size"):
        dmt22.io.EventWriter(path, width=size[0], height=size[1])  # before any chunk
    assert not path.exists()
    dmt22.io.write(path, _events())
    assert dmt22.io.read(path).equals(_events())


def test_filter_of_a_davis346_recording_keeps_its_sensor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ev = dmt22.io.read(edat24_path("pick"))[:3000]
    rec = tmp_path / "rec346.aedat"
    dmt22.io.write(rec, dmt22.Events(ev.x + 100, ev.y + 70, ev.t, ev.p, 346, 260))
    out = tmp_path / "out.csv"
    assert main(["filter", str(rec), "-o", str(out)]) == 0
    assert dmt22.io.sensor_of(out)[:2] == (346, 260)  # before: x[0] = 281 ... must be < 240
    capsys.readouterr()
    assert main(["filter", str(rec), "-o", str(tmp_path / "out.npy")]) == 1
    assert "holds no sensor size" in capsys.readouterr().err
    assert not (tmp_path / "out.npy").exists()


# ---------------------------------------------------------------- 07: columns changed in place


@pytest.mark.parametrize("fmt", ["npz", "csv", "npy"])
@pytest.mark.parametrize(
    ("column", "index", "value"), [("x", 3, 65000), ("y", 7, 180), ("t", 5, -(10**9))]
)
def test_every_writer_refuses_columns_changed_in_place(
    tmp_path: Path, fmt: str, column: str, index: int, value: int
) -> None:
    e = _events()
    getattr(e, column)[index] = value
    path = tmp_path / f"e.{fmt}"
    with pytest.raises(BadEventsError) as info:  # before: written, then unreadable
        dmt22.io.write(path, e)
    assert info.value.column == column
    assert not path.exists()
    for aedat in ("aedat", "aedat4"):  # as the AEDAT writers refused already
        with pytest.raises(BadEventsError):
            dmt22.io.write(tmp_path / f"e.{aedat}", e)


@pytest.mark.parametrize("fmt", ["npz", "csv", "npy"])
def test_the_streaming_writer_checks_each_chunk(tmp_path: Path, fmt: str) -> None:
    e = _events()
    bad = _events()
    bad.x[3] = 65000
    path = tmp_path / f"s.{fmt}"
    with pytest.raises(BadEventsError), dmt22.io.EventWriter(path) as w:
        w.write(bad)
    # a chunk earlier than the one before
    w = dmt22.io.EventWriter(path)
    w.write(e[100:])
    with pytest.raises(BadEventsError, match=r"earlier than the last event"):
        w.write(e[:100])
    w.abort()
    assert not path.exists()


def test_mirror_refuses_x_outside_the_sensor() -> None:
    e = _events()
    e.x[3] = 65000
    with pytest.raises(BadEventsError, match=r"x\[3\] = 65000 is outside"):
        dmt22.features.mirror(e)  # before: x = 775, (239 - 65000) mod 2^16
    assert dmt22.features.mirror(_events()).x[0] == 239


@pytest.mark.parametrize("name", ["x", "y", "t", "p", "width", "height"])
def test_extra_cannot_replace_an_event_member(tmp_path: Path, name: str) -> None:
    path = tmp_path / "e.npz"
    with pytest.raises(Dmt22Error, match=r"would replace the events' own member"):
        dmt22.io.write(path, _events(), extra={name: np.zeros(500)})
    assert not path.exists()


@pytest.mark.parametrize("name", ["../evil", "a/b", "a\0b", "", "1st", "a.npy", "é", 5])
def test_extra_names_are_plain_names(tmp_path: Path, name: object) -> None:
    path = tmp_path / "e.npz"
    with pytest.raises(Dmt22Error, match=r"is not a plain name"):
        dmt22.io.write(path, _events(), extra={name: np.zeros(500)})  # type: ignore[dict-item]
    assert not path.exists()


@pytest.mark.parametrize("values", [[1, 2, 3], np.zeros(501), 7, np.zeros((0,))])
def test_extra_has_one_value_per_event(tmp_path: Path, values: object) -> None:
    path = tmp_path / "e.npz"
    with pytest.raises(BadEventsError, match=r"one value per event \(500\)"):
        dmt22.io.write(path, _events(), extra={"q": values})
    assert not path.exists()


def test_extra_is_checked_and_kept(tmp_path: Path) -> None:
    path = tmp_path / "e.npz"
    with pytest.raises(Dmt22Error, match=r"Python objects"):
        dmt22.io.write(path, _events(), extra={"o": np.array([None] * 500)})
    with pytest.raises(Dmt22Error, match=r"npz only"):
        dmt22.io.write(tmp_path / "e.csv", _events(), extra={"origin": np.zeros(500)})
    origin = np.arange(500, dtype=np.uint8) % 3
    dmt22.io.write(path, _events(), extra={"origin": origin})
    with dmt22.io.open(path) as r:
        assert np.array_equal(r.extra["origin"], origin)
        assert r.read().equals(_events())


# ---------------------------------------------------------------- 08: model class names


@pytest.mark.parametrize(
    "classes",
    [
        ["Pick,Up", "Place", "Screw", "Hold", "Idle"],
        ["Pick\nUp", "Place", "Screw", "Hold", "Idle"],
        ["PickUp", "Place\u2028", "Screw", "Hold", "Idle"],
        [" PickUp", "Place", "Screw", "Hold", "Idle"],
        ["PickUp", "3", "Screw", "Hold", "Idle"],
        ["PickUp", "pickup", "Screw", "Hold", "Idle"],
        ["label", "Place", "Screw", "Hold", "Idle"],
    ],
)
def test_model_class_names_no_label_file_holds_are_refused(
    tmp_path: Path, classes: list[str]
) -> None:
    onnx = require("onnx", "dmt22[onnx]")
    require("onnxruntime", "dmt22[onnx]")
    model = onnx.load(str(Path(dmt22.__file__).parent / "run" / "models" / "rn-roi.onnx"))
    for prop in model.metadata_props:
        if prop.key == "dmt22":
            meta = json.loads(prop.value)
            meta["classes"] = classes
            prop.value = json.dumps(meta)
    path = tmp_path / "bad.onnx"
    onnx.save(model, str(path))
    with pytest.raises(BadModelError, match=r"bad\.onnx: classes: ") as info:
        Classifier(path)  # before: loaded, and classify -o wrote a corrupt CSV
    assert info.value.key == "classes"


def test_export_refuses_class_names_no_label_file_holds() -> None:
    from dmt22.learn.export import model_metadata

    require("onnxruntime", "dmt22[onnx]")
    pipe = Classifier("builtin:rn-roi").pipeline
    with pytest.raises(BadModelError, match=r"cannot export: classes: ") as info:
        model_metadata("rn-roi", pipe, ["Pick,Up", "Place"])
    assert info.value.key == "classes"
    assert json.loads(model_metadata("rn-roi", pipe, ["PickUp", "Place"])["dmt22"])["classes"]


# ---------------------------------------------------------------- 09: label files


@pytest.mark.parametrize(
    ("segments", "message"),
    [
        ([Segment("Pick\nUp", 0, 1)], r"not one of the classes"),
        ([Segment("Pick,Up", 0, 1)], r"not one of the classes"),
        ([Segment("Dance", 0, 1)], r"not one of the classes"),
        ([Segment("PickUp", -5, -10)], r"must be in 0\.\.2\^63-1"),
        ([Segment("PickUp", 10, 5)], r"end_us 5 is not after start_us 10"),
        ([Segment("PickUp", 0, 1 << 63)], r"must be in 0\.\.2\^63-1"),
        ([Segment("PickUp", 1.5, 3)], r"start_us must be a whole number"),  # type: ignore[arg-type]
        ([Segment("PickUp", 0, 10), Segment("Idle", 5, 20)], r"segment 1 overlaps segment 0"),
    ],
)
def test_write_labels_refuses_what_read_labels_refuses(
    tmp_path: Path, segments: list[Segment], message: str
) -> None:
    path = tmp_path / "l.csv"
    with pytest.raises(Dmt22Error, match=message):  # before: written, then unreadable
        write_labels(path, segments)
    assert not path.exists()


def test_write_labels_reads_back_as_written(tmp_path: Path) -> None:
    path = tmp_path / "l.csv"
    segs = [Segment("Idle", 10, 20), Segment("PickUp", 0, 10)]
    write_labels(path, segs)
    assert read_labels(path) == sorted(segs, key=lambda s: s.start_us)
    mine = ("Wave", "Point")
    write_labels(path, [Segment("Point", 0, 5)], classes=mine)
    assert read_labels(path, classes=mine) == [Segment("Point", 0, 5)]
    with pytest.raises(Dmt22Error, match=r"holds a comma"):
        write_labels(path, [Segment("a,b", 0, 5)], classes=("a,b",))


@pytest.mark.parametrize("label", ["²", "--1", "٣"])
def test_a_label_that_is_not_an_ascii_index_is_a_bad_file(tmp_path: Path, label: str) -> None:
    path = tmp_path / "l.csv"
    path.write_text(f"{label},0,10\n")
    with pytest.raises(Dmt22Error, match=r"unknown class"):  # before: int() ValueError
        read_labels(path)


def test_the_class_name_rule() -> None:
    assert class_names_problem(dmt22.labels.CLASSES) is None
    assert class_names_problem(["a", "A"]) == "class names 'a' and 'A' differ only in case"
    assert "not UTF-8" in (class_names_problem(["\udc80"]) or "")


# ---------------------------------------------------------------- 16: replay over jAER UDP


@pytest.mark.parametrize(
    ("t", "message"),
    [
        ([-(10**6), -5], r"t\[0\] = -1000000: jAER's UDP stream stores times of 0 us or more"),
        ([0, 11 * 3600 * 10**6], r"t\[1\] = 39600000000: a pause of 39600000000 us"),
    ],
)
def test_replay_refuses_times_jaer_cannot_hold(t: list[int], message: str) -> None:
    e = dmt22.Events([1, 2], [1, 2], t, [True, False])
    sock, port = _udp_port()
    sock.settimeout(0.2)
    with sock:
        with pytest.raises(BadEventsError, match=message) as info:
            replay_udp(e, "127.0.0.1", port, speed=0)  # before: sent modulo 2^32
        assert info.value.column == "t"
        with pytest.raises(TimeoutError):
            sock.recv(100)  # nothing was sent
    with pytest.raises(BadEventsError, match=message):
        _core.jaer_udp_encode(e)


def test_replay_checks_every_repeat_before_sending() -> None:
    # a pause of 2^31 + 5 us that does not wrap the first time, but wraps the second
    e = dmt22.Events([1, 2], [1, 2], [0, (1 << 31) + 5], [True, False])
    sock, port = _udp_port()
    sock.settimeout(0.2)
    with sock:
        assert replay_udp(e, "127.0.0.1", port, speed=0) == 1
        assert len(sock.recv(100)) == 20
        with pytest.raises(BadEventsError, match=r"time 2 of 3 .*a pause of"):
            replay_udp(e, "127.0.0.1", port, speed=0, repeat=3)
        with pytest.raises(TimeoutError):
            sock.recv(100)
    assert replay_udp(_events(), "127.0.0.1", port, speed=0, repeat=3, max_events=1000) == 3


def test_replay_cli_refuses_negative_times(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "neg.npz"
    dmt22.io.write(path, dmt22.Events([1, 2], [1, 2], [-(10**6), -5], [True, False]))
    sock, port = _udp_port()
    with sock:
        code = main(["replay", str(path), "--udp", f"127.0.0.1:{port}", "--speed", "0"])
    assert code == 1
    assert "dmt22 replay: error: t[0] = -1000000" in capsys.readouterr().err
