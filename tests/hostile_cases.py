"""Hostile inputs, one function per case, each run by tests/test_hostile.py in its own process.

A case builds its input in a scratch folder (bytes written with ``struct`` from the documented
layouts, never with dmt22's own writers) and calls the API or the CLI on it. ``run`` prints one
JSON line saying what happened: the exception's class and attributes, or the CLI's status and
stderr. The parent asserts a clean, named result; a signal (SIGABRT from a failed allocation,
SIGKILL) shows as a negative return code.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

# ---------------------------------------------------------------- file builders


def aedat2(path: Path, records: list[tuple[int, int]], chip: str = "DAVIS240C") -> Path:
    """AEDAT 2.0: header lines, then big-endian (u32 address, u32 timestamp) records."""
    head = f"#!AER-DAT2.0\r\n#AEChip: {chip}\r\n#End Of ASCII Header\r\n".encode()
    path.write_bytes(head + b"".join(struct.pack(">II", a, t) for a, t in records))
    return path


def davis_address(x: int, y: int, on: bool) -> int:
    """DAVIS polarity-event address: y in bits 22-30, x in bits 12-21, polarity bit 11."""
    return (y << 22) | (x << 12) | (int(on) << 11)


def io_header(xml: str, compression: int = 0) -> bytes:
    """An AEDAT 4 IOHeader flatbuffer (compression, data table -1, description), size-prefixed."""
    fb = struct.pack("<I", 16) + bytes([10, 0, 24, 0, 4, 0, 16, 0, 8, 0, 0, 0])
    fb += struct.pack("<iiIIq", 12, compression, 16, 0, -1)
    raw = xml.encode()
    fb += struct.pack("<I", len(raw)) + raw + b"\0"
    return struct.pack("<I", len(fb)) + fb


def stream_xml(width: int, height: int) -> str:
    """The description of one event stream of a `width` x `height` sensor."""
    return (
        '<dv version="2.0"><node name="outInfo" path="/outInfo/"><node name="0" '
        'path="/outInfo/0/"><attr key="typeIdentifier" type="string">EVTS</attr><node '
        'name="info" path="/outInfo/0/info/"><attr key="sizeX" type="int">'
        f'{width}</attr><attr key="sizeY" type="int">{height}</attr></node></node></node></dv>'
    )


def event_packet(events: list[tuple[int, int, int, bool]]) -> bytes:
    """An AEDAT 4 event packet flatbuffer (size-prefixed) of 16-byte events."""
    fb = (
        struct.pack("<I", 12)
        + bytes([6, 0, 8, 0, 4, 0, 0, 0])
        + struct.pack("<iII", 8, 4, len(events))
    )
    for t, x, y, p in events:
        fb += struct.pack("<qhhB3x", t, x, y, int(p))
    return struct.pack("<I", len(fb)) + fb


def framed(stream: int, payload: bytes) -> bytes:
    """A packet as stored: i32 stream id, u32 size, payload."""
    return struct.pack("<iI", stream, len(payload)) + payload


def _xxh32(data: bytes, seed: int = 0) -> int:
    """xxHash32 (the LZ4 frame header checksum), from its specification."""
    p1, p2, p3, p4, p5 = 2654435761, 2246822519, 3266489917, 668265263, 374761393
    m = 0xFFFFFFFF

    def rotl(v: int, r: int) -> int:
        return ((v << r) | (v >> (32 - r))) & m

    n, i = len(data), 0
    if n >= 16:
        acc = [(seed + p1 + p2) & m, (seed + p2) & m, seed & m, (seed - p1) & m]
        while i + 16 <= n:
            for k in range(4):
                lane = struct.unpack_from("<I", data, i + 4 * k)[0]
                acc[k] = (rotl((acc[k] + lane * p2) & m, 13) * p1) & m
            i += 16
        h = (rotl(acc[0], 1) + rotl(acc[1], 7) + rotl(acc[2], 12) + rotl(acc[3], 18)) & m
    else:
        h = (seed + p5) & m
    h = (h + n) & m
    while i + 4 <= n:
        h = (rotl((h + struct.unpack_from("<I", data, i)[0] * p3) & m, 17) * p4) & m
        i += 4
    while i < n:
        h = (rotl((h + data[i] * p5) & m, 11) * p1) & m
        i += 1
    h ^= h >> 15
    h = (h * p2) & m
    h ^= h >> 13
    h = (h * p3) & m
    return h ^ (h >> 16)


def lz4_bomb(out_bytes: int) -> bytes:
    """An LZ4 frame of about `out_bytes` zeros in ~1/250 of that: 4 MB blocks, each one literal
    and one long match (255 output bytes per input byte), then the five closing literals."""
    descriptor = bytes([0x60, 0x70])  # version 1, independent blocks; 4 MB blocks
    frame = struct.pack("<I", 0x184D2204) + descriptor + bytes([(_xxh32(descriptor) >> 8) & 0xFF])
    per_block = (4 << 20) - 64
    extra = (per_block - 1 - 5 - 4 - 15) // 255
    block = (
        bytes([0x1F, 0])
        + struct.pack("<H", 1)
        + b"\xff" * extra
        + b"\x00"
        + bytes([0x50])
        + bytes(5)
    )
    for _ in range(-(-out_bytes // per_block)):
        frame += struct.pack("<I", len(block)) + block
    return frame + struct.pack("<I", 0)


def aedat4(path: Path, width: int, height: int, packets: list[bytes], compression: int = 0) -> Path:
    """An AEDAT 4 file: magic, IOHeader, stored packets."""
    body = b"#!AER-DAT4.0\r\n" + io_header(stream_xml(width, height), compression)
    path.write_bytes(body + b"".join(packets))
    return path


def onnx_model(path: Path, metadata: str | None, outputs: int = 5) -> Path:
    """An ONNX identity-like model (input 'features', output 'logits') with `metadata` as its
    'dmt22' entry (None: no entry)."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("features", TensorProto.FLOAT, ["b", "s", 4])
    y = helper.make_tensor_value_info("logits", TensorProto.FLOAT, ["b", "s", outputs])
    w = helper.make_tensor("w", TensorProto.FLOAT, [4, outputs], [0.0] * (4 * outputs))
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["features", "w"], ["logits"])], "g", [x], [y], [w]
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if metadata is not None:
        entry = model.metadata_props.add()
        entry.key, entry.value = "dmt22", metadata
    onnx.save(model, str(path))
    return path


def meta(**changes: Any) -> str:
    """Valid ROI model metadata with `changes` applied (a key set to ... is removed)."""
    from dmt22.run.infer import MODEL_FORMAT

    pipeline = {
        "version": 1,
        "kind": "roi",
        "width": 240,
        "height": 180,
        "filters": None,
        "step_us": 30000,
    }
    info: dict[str, Any] = {
        "format": MODEL_FORMAT,
        "classes": ["a", "b", "c", "d", "e"],
        "pipeline": pipeline,
    }
    for key, value in changes.items():
        target, name = (pipeline, key[9:]) if key.startswith("pipeline_") else (info, key)
        if value is ...:
            target.pop(name, None)
        else:
            target[name] = value
    return json.dumps(info)


def npz_forged(path: Path, claim: int) -> Path:
    """A small npz whose zip directory claims a member of `claim` bytes (a zip bomb's shape)."""
    zipfile.ZipFile(path, "w").close()
    npy = (
        b"\x93NUMPY\x01\x00"
        + struct.pack("<H", 118)
        + b"{'descr': '<i8', 'fortran_order': False, 'shape': (8,), }".ljust(117)
        + b"\n"
    )
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("t.npy", npy + bytes(64))
    data = bytearray(path.read_bytes())
    # patch the uncompressed size in the local header (offset 22) and the central directory
    struct.pack_into("<I", data, 22, claim & 0xFFFFFFFF)
    cd = data.rfind(b"PK\x01\x02")
    struct.pack_into("<I", data, cd + 24, claim & 0xFFFFFFFF)
    path.write_bytes(bytes(data))
    return path


def npz_header_lies(path: Path) -> Path:
    """An npz whose npy header claims 10^12 elements in a 200-byte member."""
    header = (
        b"{'descr': '<i8', 'fortran_order': False, 'shape': (1000000000000,), }".ljust(117) + b"\n"
    )
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", 118) + header
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in ("x", "y", "t", "p"):
            zf.writestr(f"{name}.npy", npy + bytes(64))
    return path


def npy(header: str, payload: bytes, version: tuple[int, int] = (1, 0)) -> bytes:
    """An npy member: magic, version, the header dict padded to 64 bytes, the payload."""
    size = 4 if version[0] >= 2 else 2
    raw = header.encode()
    pad = (-(6 + 2 + size + len(raw) + 1)) % 64
    head = raw + b" " * pad + b"\n"
    length = struct.pack("<I" if size == 4 else "<H", len(head))
    return b"\x93NUMPY" + bytes(version) + length + head + payload


def npz_members(path: Path, members: dict[str, bytes]) -> Path:
    """An npz (a zip) of the given npy members, deflated."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(f"{name}.npy", data)
    return path


def npz_object_member(path: Path) -> Path:
    """An npz whose ``t`` member is an object array: its payload is a pickle, never pointers."""
    obj = "{'descr': '|O', 'fortran_order': False, 'shape': (4,), }"
    i8 = "{'descr': '<i8', 'fortran_order': False, 'shape': (4,), }"
    # 32 bytes where the pointers of 4 objects would go: read as such they point anywhere
    return npz_members(path, {"x": npy(i8, bytes(32)), "t": npy(obj, b"\xff" * 32)})


# ---------------------------------------------------------------- cases


def cli(*argv: str) -> dict[str, Any]:
    """Run the CLI in-process; report its status and stderr."""
    import io as _io
    from contextlib import redirect_stderr, redirect_stdout

    from dmt22.cli import main

    err = _io.StringIO()
    with redirect_stderr(err), redirect_stdout(_io.StringIO()):
        status = main(list(argv))
    return {"status": status, "stderr": err.getvalue()}


def _wraps(d: Path) -> Path:
    # 1.6 KB: 200 records whose 32-bit timestamps wrap 100 times (about 5 days of frames)
    a = davis_address(10, 10, True)
    return aedat2(d / "wraps.aedat", [(a, 0 if k % 2 == 0 else 0xFFFF_FFFF) for k in range(200)])


def _gap(d: Path) -> Path:
    a = davis_address(10, 10, True)
    return aedat2(d / "gap.aedat", [(a, 0), (a, 71 * 60 * 1_000_000)])


def case_tbr_many_wraps(d: Path) -> Any:
    import dmt22

    return dmt22.features.tbr(dmt22.io.read(_wraps(d)))


def case_cli_tbr_many_wraps(d: Path) -> Any:
    return cli("features", str(_wraps(d)), "--kind", "tbr")


def case_cli_denoise_bench_aedat2_wrap_jump(d: Path) -> Any:
    # 300 events whose timestamps go back once, read as a 32-bit wrap: a 1,881 s span, over
    # which noise injection used to ask for 906 MB at once and abort (SIGABRT)
    a = davis_address(10, 10, True)
    first = [(a, 0x9000_0000 + k * 10_000) for k in range(150)]
    path = aedat2(d / "jump.aedat", first + [(a, k * 10_000) for k in range(150)])
    out = str(d / "bench")
    argv = ["--out", out, "--methods", "chain", "--no-figures", "--quiet"]
    return cli("denoise-bench", str(path), *argv)


def case_csv_header_size_not_a_number(d: Path) -> Any:
    # faery's t,x@W,y@H,on with W = -1: it was read as no size, a silent 240 x 180
    import dmt22

    path = d / "neg.csv"
    path.write_text("t,x@-1,y@1e3,on\n1,0,0,1\n")
    return dmt22.io.read(path)


def _dat(d: Path, width: str) -> Path:
    # a Prophesee DAT header (version 2), the CD type and size bytes, one event
    head = f"% Version 2\n% Width {width}\n% Height 180\n".encode()
    path = d / "w.dat"
    path.write_bytes(head + bytes([0x0C, 8]) + struct.pack("<II", 5, 1 | 1 << 14))
    return path


def case_dat_huge_width(d: Path) -> Any:
    # it said "the header gives no sensor size"
    import dmt22

    return dmt22.io.read(_dat(d, "100000"))


def case_dat_width_not_a_number(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(_dat(d, "-5"))


def case_tbr_71_minute_gap(d: Path) -> Any:
    import dmt22

    return dmt22.features.tbr(dmt22.io.read(_gap(d)))


def case_cli_tbr_71_minute_gap(d: Path) -> Any:
    return cli("features", str(_gap(d)), "--kind", "tbr")


def case_tbr_stream_advance_gap(d: Path) -> Any:
    import dmt22

    acc = dmt22.features.TbrAccumulator()
    acc.push(dmt22.Events([1], [1], [0], [True]))
    return acc.advance(71 * 60 * 1_000_000)


def case_roi_gap_past_max_bytes(d: Path) -> Any:
    import dmt22

    events = dmt22.io.read(_gap(d))
    return dmt22.features.roi(events, step_us=1, max_bytes=1 << 20)


def case_aedat4_huge_sensor_read(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(
        aedat4(d / "big.aedat4", 65534, 65534, [framed(0, event_packet([(1, 5, 5, True)]))])
    )


def case_cli_filter_aedat4_huge_sensor(d: Path) -> Any:
    return cli("filter", str(aedat4(d / "big.aedat4", 65534, 65534, [])))


def case_cli_features_aedat4_huge_sensor(d: Path) -> Any:
    return cli("features", str(aedat4(d / "big.aedat4", 65534, 65534, [])), "--kind", "roi")


def case_aedat4_inflated_packet(d: Path) -> Any:
    import dmt22

    path = aedat4(d / "bomb.aedat4", 240, 180, [framed(0, lz4_bomb(300 << 20))], compression=1)
    return dmt22.io.read(path)


def case_aedat4_read_ahead_of_bombs(d: Path) -> Any:
    """Six packets that each inflate to 252 MiB of zeros (under the 256 MiB a packet may
    reach), 6 MiB on disk: enough for a whole read to inflate ahead on a second thread, which
    holds at most a few such packets at once."""
    import dmt22

    bombs = [framed(0, lz4_bomb(250 << 20)) for _ in range(6)]
    path = aedat4(d / "bombs.aedat4", 240, 180, bombs, compression=1)
    assert path.stat().st_size > 4 << 20
    return dmt22.io.read(path)


def case_dv_wire_inflated_packet(d: Path) -> Any:
    from dmt22 import _core

    wire = io_header(stream_xml(240, 180), 1) + framed(0, lz4_bomb(300 << 20))
    return _core.DvStreamDecoder("dv://test").feed(wire)


def case_dv_wire_huge_sensor(d: Path) -> Any:
    from dmt22 import _core

    return _core.DvStreamDecoder("dv://test").feed(io_header(stream_xml(65534, 65534)))


def case_sparse_4gib_aedat2_read(d: Path) -> Any:
    import dmt22

    path = aedat2(d / "sparse.aedat", [])
    with open(path, "r+b") as f:
        f.truncate(4 << 30)
    return dmt22.io.read(path)


def case_sparse_4gib_evt3_read(d: Path) -> Any:
    import dmt22

    # the columns' room comes from the bytes on disk (one event per 16-bit word)
    path = d / "sparse.raw"
    path.write_bytes(b"% evt 3.0\n% geometry 240x180\n% end\n")
    with open(path, "r+b") as f:
        f.truncate(4 << 30)
    return dmt22.io.read(path)


def case_sparse_4gib_aedat4_read(d: Path) -> Any:
    import dmt22

    # the columns' room comes from the bytes on disk (an estimate of 4 bytes an event)
    path = aedat4(d / "sparse.aedat4", 240, 180, [])
    with open(path, "r+b") as f:
        f.truncate(4 << 30)
    return dmt22.io.read(path)


def case_user_sensor_filter_chain(d: Path) -> Any:
    import dmt22

    return dmt22.filters.FilterChain(65534, 65534)


def case_user_sensor_tbr(d: Path) -> Any:
    import dmt22

    return dmt22.features.TbrAccumulator(65534, 65534)


def case_user_sensor_events(d: Path) -> Any:
    import dmt22

    return dmt22.Events([1], [1], [0], [True], width=20000, height=20000)


# model cases: (metadata, outputs); the parent writes the file (importing onnx takes seconds),
# the case's own process only loads it
MODELS: dict[str, tuple[Callable[[], str], int]] = {
    "model_huge_sensor": (lambda: meta(pipeline_width=65534, pipeline_height=65534), 5),
    "model_1us_step": (lambda: meta(pipeline_step_us=1), 5),
    "model_metadata_list": (lambda: "[1, 2, 3]", 5),
    "model_metadata_null": (lambda: "null", 5),
    "model_classes_int": (lambda: meta(classes=5), 5),
    "model_classes_string": (lambda: meta(classes="abcde"), 5),
    "model_classes_repeat": (lambda: meta(classes=["a", "a", "b", "c", "d"]), 5),
    "model_classes_vs_outputs": (meta, 3),
    "model_nan_std": (
        lambda: meta(pipeline_mean=[0, 0, 0, 0], pipeline_std=[1, float("nan"), 1, 1]),
        5,
    ),
    "model_deep_nesting": (lambda: "[" * 100_000 + "]" * 100_000, 5),
    "model_step_bool": (lambda: meta(pipeline_step_us=True), 5),
    "cli_classify_huge_sensor": (lambda: meta(pipeline_width=65534, pipeline_height=65534), 5),
}


def prepare(name: str, d: Path) -> None:
    """Write what case `name` needs that is slow to make (model files), in the parent."""
    if name in MODELS:
        make, outputs = MODELS[name]
        onnx_model(d / "m.onnx", make(), outputs)


def _load_model(d: Path) -> Any:
    from dmt22.run.infer import Classifier

    return Classifier(d / "m.onnx")


for _name in MODELS:
    if _name.startswith("model_"):
        globals()[f"case_{_name}"] = _load_model


def case_cli_classify_huge_sensor(d: Path) -> Any:
    return cli("classify", str(d / "m.onnx"), str(_gap(d)))


def case_npz_directory_claims_2gb(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(npz_forged(d / "bomb.npz", 2_000_000_000))


def case_npz_header_claims_too_much(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(npz_header_lies(d / "lies.npz"))


def case_npz_object_member(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(npz_object_member(d / "objects.npz"))


def case_npz_object_field(d: Path) -> Any:
    from dmt22.io.npz import read_npz

    rec = "{'descr': [('a', '<i8'), ('b', '|O')], 'fortran_order': False, 'shape': (2,), }"
    return read_npz(npz_members(d / "fields.npz", {"t": npy(rec, b"\xff" * 32)}))


def case_npz_not_a_zip(d: Path) -> Any:
    import dmt22

    path = d / "junk.npz"
    path.write_bytes(b"PK\x03\x04" + b"\xff" * 200)
    return dmt22.io.read(path)


def case_npz_too_many_members(d: Path) -> Any:
    from dmt22.io.npz import MAX_MEMBERS, read_npz

    empty = npy("{'descr': '<i8', 'fortran_order': False, 'shape': (0,), }", b"")
    members = {f"m{i}": empty for i in range(MAX_MEMBERS + 1)}
    return read_npz(npz_members(d / "many.npz", members))


def case_npz_npy_version_3(d: Path) -> Any:
    import dmt22

    i8 = "{'descr': '<i8', 'fortran_order': False, 'shape': (4,), }"
    return dmt22.io.read(npz_members(d / "v3.npz", {"t": npy(i8, bytes(32), (3, 0))}))


def case_npz_member_cut_short(d: Path) -> Any:
    from dmt22.io.npz import read_npz

    # the header claims 8 int64 (64 bytes), the member holds 10: the directory agrees with
    # the member, so the size check passes and the read must find the end
    i8 = "{'descr': '<i8', 'fortran_order': False, 'shape': (8,), }"
    path = npz_members(d / "short.npz", {"t": npy(i8, bytes(10))})
    return read_npz(path)


def case_label_end_1e30(d: Path) -> Any:
    from dmt22.labels import read_labels

    (d / "l.csv").write_text("label,start_us,end_us\nPickUp,0,1000000000000000000000000000000\n")
    return read_labels(d / "l.csv")


def case_label_negative_start(d: Path) -> Any:
    from dmt22.labels import read_labels

    (d / "l.csv").write_text("PickUp,-5,10\n")
    return read_labels(d / "l.csv")


def _corpus(d: Path, path: str, labels: str = "r_labels.csv") -> Path:
    root = d / "corpus"
    root.mkdir()
    entry = {
        "subject": 1,
        "setup": "right",
        "object": "r",
        "take": 1,
        "path": path,
        "labels": labels,
    }
    (root / "corpus.json").write_text(json.dumps({"recordings": [entry]}))
    return root


def case_corpus_dotdot(d: Path) -> Any:
    from dmt22.learn.corpus import discover

    (d / "secret.npz").write_bytes(b"x")
    return discover(_corpus(d, "../secret.npz"))


def case_corpus_absolute(d: Path) -> Any:
    from dmt22.learn.corpus import discover

    return discover(_corpus(d, "/etc/passwd"))


def case_corpus_symlink_out(d: Path) -> Any:
    from dmt22.learn.corpus import discover

    root = _corpus(d, "link.npz")
    (root / "link.npz").symlink_to("/etc/passwd")
    return discover(root)


def case_corpus_not_a_list(d: Path) -> Any:
    from dmt22.learn.corpus import discover

    root = d / "corpus"
    root.mkdir()
    (root / "corpus.json").write_text('{"recordings": {"a": 1}}')
    return discover(root)


def case_corpus_deep_nesting(d: Path) -> Any:
    from dmt22.learn.corpus import discover

    root = d / "corpus"
    root.mkdir()
    (root / "corpus.json").write_text("[" * 100_000 + "]" * 100_000)
    return discover(root)


def _fifo(d: Path) -> Path:
    path = d / "fifo.aedat"
    os.mkfifo(path)
    return path


def case_fifo_read(d: Path) -> Any:
    import dmt22

    return dmt22.io.read(_fifo(d))


def case_cli_info_fifo(d: Path) -> Any:
    return cli("info", str(_fifo(d)))


def case_core_reader_fifo(d: Path) -> Any:
    from dmt22 import _core

    return _core.EventReader(_fifo(d), format="aedat2")


def case_labels_fifo(d: Path) -> Any:
    from dmt22.labels import read_labels

    return read_labels(_fifo(d))


CASES: dict[str, Callable[[Path], Any]] = {
    name[5:]: fn for name, fn in sorted(globals().items()) if name.startswith("case_")
}


def run(name: str, scratch: str) -> None:
    """Run case `name` in `scratch`; print one JSON line with what happened."""
    try:
        result = CASES[name](Path(scratch))
    except Exception as e:  # the point: report whatever comes out
        attrs = {k: v for k, v in vars(e).items() if isinstance(v, str | int | type(None))}
        print(
            json.dumps(
                {
                    "raised": type(e).__name__,
                    "module": type(e).__module__,
                    "message": str(e),
                    "attrs": attrs,
                }
            )
        )
        return
    if isinstance(result, dict) and "status" in result:
        print(json.dumps({"cli": result}))
    else:
        print(json.dumps({"returned": type(result).__name__}))


if __name__ == "__main__":
    run(sys.argv[1], sys.argv[2])
