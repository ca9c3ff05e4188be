"""Regressions of an independent review: bad input ends in a dmt22.errors class.

As docs/robustness.md promises: never a hang, another exception type or a silently wrong result.

Cases that could hang or take the process down (an 80 MB CSV header, a FIFO in a ROS 2 bag
folder) run in their own process under an address-space limit (``RLIMIT_AS``, 2 GiB) and a
timeout, and print what they ended in.
"""

from __future__ import annotations

import os
import stat
import struct
import threading
from pathlib import Path

import dmt22
import numpy as np
import pytest
from dmt22.errors import BadFileError, BadModelError
from dmt22.labels import read_labels
from helpers import edat24_path, fifo_reader, require, run_isolated

# ---------------------------------------------------------------- label files


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("PickUp,0.5,10.7\nPlace,20,30\n", r"l\.csv:1: start_us and end_us must be integers"),
        ("PickUp,0,10,zzz\n", r"l\.csv:1: expected label,start_us,end_us"),
        ("pickup,0,1e3\n", r"l\.csv:1: start_us and end_us must be integers"),
        ("0,0,10.5\n", r"l\.csv:1: start_us and end_us must be integers"),  # a class index
    ],
)
def test_a_first_row_of_a_known_class_is_data_not_a_header(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "l.csv"
    path.write_text(text)
    with pytest.raises(BadFileError, match=message):  # before: dropped without a word
        read_labels(path)


def test_a_header_is_skipped_and_a_first_row_of_a_class_is_not(tmp_path: Path) -> None:
    path = tmp_path / "l.csv"
    path.write_text("label,start_us,end_us\nPickUp,0,10\n")
    assert [(s.label, s.start_us) for s in read_labels(path)] == [("PickUp", 0)]
    path.write_text("start_us, end_us\n5, 10\n")
    assert [s.end_us for s in read_labels(path, default_label="Idle")] == [10]
    path.write_text("Idle,0,10\nPickUp,10,20\n")
    assert [s.label for s in read_labels(path)] == ["Idle", "PickUp"]
    path.write_text("Idle,0,ten\nPickUp,10,20\n")  # before: a header, Idle dropped
    with pytest.raises(BadFileError, match=r"l\.csv:1: start_us and end_us must be integers"):
        read_labels(path)


# ---------------------------------------------------------------- a model scoring NaN


def _non_finite_model(tmp_path: Path, value: float) -> Path:
    """A model with rn-roi's metadata whose logits are every input's sum times `value`."""
    onnx = require("onnx", "dmt22[onnx]")
    require("onnxruntime", "dmt22[onnx]")
    from onnx import TensorProto, helper

    src = onnx.load(str(Path(dmt22.__file__).parent / "run" / "models" / "rn-roi.onnx"))
    inp, out = src.graph.input[0], src.graph.output[0]
    nodes = [
        helper.make_node("ReduceSum", [inp.name, "axis"], ["sum"], keepdims=1),
        helper.make_node("Mul", ["sum", "value"], ["scaled"]),
        helper.make_node("Tile", ["scaled", "repeats"], [out.name]),
    ]
    inits = [
        helper.make_tensor("axis", TensorProto.INT64, [1], [2]),
        helper.make_tensor("value", TensorProto.FLOAT, [1], [value]),
        helper.make_tensor("repeats", TensorProto.INT64, [3], [1, 1, 5]),
    ]
    graph = helper.make_graph(nodes, "non_finite", [inp], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = src.ir_version
    for kv in src.metadata_props:
        entry = model.metadata_props.add()
        entry.key, entry.value = kv.key, kv.value
    path = tmp_path / "non_finite.onnx"
    onnx.save(model, str(path))
    return path


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_scores_are_a_bad_model_error(tmp_path: Path, value: float) -> None:
    from dmt22.cli import main
    from dmt22.run.infer import Classifier

    path = _non_finite_model(tmp_path, value)
    clf = Classifier(path)
    events = dmt22.io.read(edat24_path("pick"))
    with pytest.raises(BadModelError, match=r"non_finite\.onnx: the model's scores are not finite"):
        clf.predict(events)  # before: every step 'PickUp', argmax of NaN
    live = clf.stream(context_steps=10, lookahead_steps=2)
    with pytest.raises(BadModelError, match="not finite") as raised:
        live.push(events)
    assert raised.value.key == "logits"
    out = tmp_path / "o.jsonl"
    args = ["classify", str(path), str(edat24_path("pick")), "--publish", f"jsonl:{out}"]
    assert main(args) == 1  # before: exit 0, every decision failed to encode


# ---------------------------------------------------------------- CSV lines


def test_an_80_mb_csv_header_is_refused_before_it_is_split(tmp_path: Path) -> None:
    path = tmp_path / "a.csv"
    with open(path, "w") as f:
        f.write("t,x,y,p" + ",z" * (40 << 20) + "\n1,1,1,1" + ",0" * 10 + "\n")
    got = run_isolated(f"report(lambda: dmt22.io.read({str(path)!r}))", tmp_path)
    assert got.get("raised") == "BadFileError", got  # before: MemoryError (1.9 GB)
    assert "line 1 is longer than 65536 characters" in got["message"], got
    assert got["message"].startswith(str(path)), got


def test_a_long_csv_row_is_refused_naming_its_line(tmp_path: Path) -> None:
    path = tmp_path / "a.csv"
    path.write_text("t,x,y,p\n1,1,1,1\n2,2,2,0" + ",0" * (1 << 20) + "\n")
    with pytest.raises(BadFileError, match=r"a\.csv: line 3 is longer than 65536 characters"):
        dmt22.io.read(path)
    path.write_text("t,x,y,p\n" + "1,2,3,1\n" * 3)  # normal lines read as before
    assert len(dmt22.io.read(path)) == 3


# ---------------------------------------------------------------- ROS 2 bag folders


def _cdr(events: list[tuple[int, int, int, int]], w: int = 240, h: int = 180) -> bytes:
    """A little-endian CDR dvs_msgs/msg/EventArray of (x, y, t_us, p) events."""
    body = struct.pack("<iI", 0, 0) + struct.pack("<I", 4) + b"cam\x00"
    body += struct.pack("<III", h, w, len(events))
    for x, y, t, p in events:
        body += b"\x00" * (-len(body) % 4)
        body += struct.pack("<HHiIB", x, y, t // 10**6, (t % 10**6) * 1000, p)
    return b"\x00\x01\x00\x00" + body


def _bag_folder(tmp_path: Path) -> tuple[Path, Path]:
    """Write a ROS 2 MCAP bag folder of 15 events; return it and its storage file."""
    require("rosbags", "dmt22[ros]")
    from dmt22.io import ros
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = tmp_path / "bag"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/events", "dvs_msgs/msg/EventArray", typestore=ros.typestore())
        for i in range(3):
            w.write(c, 1000 + i, _cdr([(i, i, i * 1000 + j, j & 1) for j in range(5)]))
    (storage,) = bag.glob("*.mcap")
    assert len(dmt22.io.read(bag)) == 15
    return bag, storage


def test_a_fifo_as_a_bags_storage_file_is_refused_not_waited_on(tmp_path: Path) -> None:
    bag, storage = _bag_folder(tmp_path)
    storage.unlink()
    os.mkfifo(storage)
    for call in (f"dmt22.io.read({str(bag)!r})", f"dmt22.io.ros.topics(Path({str(bag)!r}))"):
        got = run_isolated(f"from pathlib import Path\nreport(lambda: {call})", tmp_path, 60)
        assert got.get("raised") == "BadFileError", got  # before: a hang
        assert got["message"].startswith(f"{storage}: not a regular file"), got
    lone = tmp_path / "lone.mcap"
    os.mkfifo(lone)
    got = run_isolated(
        f"from pathlib import Path\nreport(lambda: dmt22.io.ros.Bag(Path({str(lone)!r})))",
        tmp_path,
        60,
    )
    assert got.get("raised") == "BadFileError", got
    assert "not a regular file" in got["message"], got


def test_a_bags_storage_file_leading_outside_its_folder_is_refused(tmp_path: Path) -> None:
    bag, storage = _bag_folder(tmp_path)
    outside = tmp_path / "outside.mcap"
    storage.rename(outside)
    storage.symlink_to(outside)
    with pytest.raises(BadFileError, match="leads outside it"):  # before: read through the link
        dmt22.io.read(bag)


# ---------------------------------------------------------------- npy and MCAP onto a stream


def _events() -> dmt22.Events:
    n = np.arange(50)
    return dmt22.Events(n % 240, n % 180, n, n % 2)


def test_npy_streams_into_a_fifo_and_dev_null_as_into_a_file(tmp_path: Path) -> None:
    events = _events()
    dmt22.io.write(tmp_path / "file.npy", events)
    want = (tmp_path / "file.npy").read_bytes()
    fifo = tmp_path / "out.npy"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = fifo_reader(fifo, got)
    for _ in range(200):  # wait for the reader to open its end
        try:
            dmt22.io.write(fifo, events)  # before: the header, then OSError
            break
        except BadFileError:
            threading.Event().wait(0.01)
    reader.join(10)
    assert got == [want]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still a FIFO, not replaced
    dmt22.io.write("/dev/null", events, format="npy")  # before: io.UnsupportedOperation


def test_an_mcap_sink_streams_into_a_fifo(tmp_path: Path) -> None:
    require("mcap", "dmt22[mcap]")
    require("rosbags", "dmt22[dev]")
    from dmt22.run.decision import Decisions
    from dmt22.run.infer import Prediction
    from dmt22.run.publish import open_sink
    from rosbags.highlevel import AnyReader

    classes = dmt22.labels.CLASSES
    probs = np.full((5, len(classes)), 1 / len(classes), np.float32)
    rois = np.full((5, 3), 10.0, np.float32)
    pred = Prediction(np.arange(5) * 30_000, np.zeros(5, np.int64), probs, classes, 30_000, rois)
    fifo = tmp_path / "out.mcap"
    os.mkfifo(fifo)
    got: list[bytes] = []
    # the reader holds the FIFO open before the sink starts: the sink is inline and opens it
    # at once, and a FIFO that nobody reads yet is refused, never waited for
    held = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    sink = open_sink(f"mcap:{fifo}").start()
    os.set_blocking(held, True)

    def read() -> None:  # from the open read end, to the end of the stream (the sink's close)
        parts = []
        while chunk := os.read(held, 1 << 16):
            parts.append(chunk)
        got.append(b"".join(parts))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    for d in Decisions().of(pred, None):
        sink.offer(d)
    sink.close()  # before: 70 bytes reached the reader, then "seek"
    reader.join(10)
    os.close(held)
    assert sink.counts()["sent"] == 5, sink.counts()
    received = tmp_path / "received.mcap"
    received.write_bytes(got[0])
    with AnyReader([received]) as bag:  # offsets in its summary agree with the bytes
        seqs = [
            int(bag.deserialize(raw, c.msgtype).id)
            for c, _, raw in bag.messages()
            if c.topic == "/dmt22/hand"
        ]
    assert seqs == list(range(5))
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def _two() -> dmt22.Events:
    return dmt22.Events([1, 2], [1, 2], [0, 10**7], [True, False])


# whole numbers and switches the core's integer types cannot hold came back from pyo3 as plain
# OverflowError / TypeError / ValueError
API_ARGUMENTS = {
    "apply subsample=-4": lambda: dmt22.filters.apply(_two(), subsample=-4),
    "apply subsample=2**40": lambda: dmt22.filters.apply(_two(), subsample=2**40),
    "apply dt_ba_us=2**64": lambda: dmt22.filters.apply(_two(), dt_ba_us=2**64),
    "apply dt_ba_us=1.5": lambda: dmt22.filters.apply(_two(), dt_ba_us=1.5),
    "apply hot_pixel='no'": lambda: dmt22.filters.apply(_two(), hot_pixel="no"),
    "roi edge=-1": lambda: dmt22.features.roi(_two(), edge=-1),
    "roi min_events=-1": lambda: dmt22.features.roi(_two(), min_events=-1),
    "roi max_bytes=-1": lambda: dmt22.features.roi(_two(), max_bytes=-1),
    "roi step_us=1.5": lambda: dmt22.features.roi(_two(), step_us=1.5),
    "tbr bits=-1": lambda: dmt22.features.tbr(_two(), bits=-1),
    "tbr t0_us=2**63": lambda: dmt22.features.tbr(_two(), t0_us=2**63),
    "TbrAccumulator.advance('a')": lambda: dmt22.features.TbrAccumulator().advance("a"),
    "RoiAccumulator.advance(2**64)": lambda: dmt22.features.RoiAccumulator().advance(2**64),
    "iter_chunks step_us=1.5": lambda: list(dmt22.io.iter_chunks(edat24_path("pick"), 1.5)),
    "iter_chunks step_us='10'": lambda: list(dmt22.io.iter_chunks(edat24_path("pick"), "10")),
    "apply threads='a'": lambda: dmt22.filters.apply(_two(), threads="a"),
    "roi threads=2**40": lambda: dmt22.features.roi(_two(), threads=2**40),
    "iter_chunks chunk_events=True": lambda: list(
        dmt22.io.iter_chunks(edat24_path("pick"), chunk_events=True)
    ),
}


@pytest.mark.parametrize("name", sorted(API_ARGUMENTS))
def test_arguments_the_core_cannot_hold_are_named_errors(name: str) -> None:
    with pytest.raises(dmt22.errors.Dmt22Error):
        API_ARGUMENTS[name]()


def test_a_socket_as_a_labels_file_is_a_bad_file_error(tmp_path: Path) -> None:
    import socket

    path = tmp_path / "sock.csv"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        with pytest.raises(BadFileError, match="not a regular file"):
            read_labels(path)
