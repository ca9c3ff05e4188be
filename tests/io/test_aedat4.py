"""AEDAT 4: files written by dv-processing (an independent writer, test-only dependency), every
compression, other streams skipped, chunked reading, corrupt files."""

from __future__ import annotations

from pathlib import Path

import dmt22
import dv_processing as dv
import pytest
from helpers import assert_chunks_join_to, edat24_path


def write_dv(
    path: Path,
    events: dmt22.Events,
    compression: str,
    *,
    triggers: bool = False,
    packet: int = 5000,
) -> None:
    cfg = dv.io.MonoCameraWriter.Config("DAVIS240C_test")
    cfg.addEventStream((events.width, events.height))
    if triggers:
        cfg.addTriggerStream()
    cfg.compression = getattr(dv.CompressionType, compression)
    writer = dv.io.MonoCameraWriter(str(path), cfg)
    for a in range(0, len(events), packet):
        store = dv.EventStore()
        for x, y, t, p in zip(
            events.x[a : a + packet].tolist(),
            events.y[a : a + packet].tolist(),
            events.t[a : a + packet].tolist(),
            events.p[a : a + packet].tolist(),
            strict=True,
        ):
            store.push_back(t, x, y, p)
        writer.writeEvents(store)
        if triggers:
            writer.writeTrigger(
                dv.Trigger(
                    int(events.t[min(a + packet, len(events)) - 1]),
                    dv.TriggerType.EXTERNAL_SIGNAL_RISING_EDGE,
                )
            )
    del writer  # closing writes the file's data table


@pytest.fixture(scope="module")
def pick() -> dmt22.Events:
    e = dmt22.io.read(edat24_path("pick"))
    return e[:30_000]


@pytest.mark.parametrize("compression", ["NONE", "LZ4", "LZ4_HIGH", "ZSTD", "ZSTD_HIGH"])
def test_every_compression_reads_back_equal(
    tmp_path: Path, pick: dmt22.Events, compression: str
) -> None:
    path = tmp_path / f"pick_{compression}.aedat4"
    write_dv(path, pick, compression)
    assert dmt22.io.detect_format(path) == "aedat4"
    back = dmt22.io.read(path)
    assert back.equals(pick)
    assert back.sensor == (240, 180)


def test_other_streams_are_skipped_and_chunks_join_to_the_stream(
    tmp_path: Path, pick: dmt22.Events
) -> None:
    path = tmp_path / "mixed.aedat4"
    write_dv(path, pick, "LZ4", triggers=True, packet=3000)
    info = dmt22.io.info(path)
    assert (info["events"], info["format"]) == (len(pick), "aedat4")
    # the trigger packets, counted by dv-processing's own reader: each one is skipped, whole
    reader = dv.io.MonoCameraRecording(str(path))
    batches = []
    while (batch := reader.getNextTriggerBatch()) is not None:
        batches.append(len(batch))
    del reader
    assert sum(batches) == len(range(0, len(pick), 3000))  # every trigger written
    assert info["skipped"] == len(batches)
    assert info["chip"] == "DAVIS240C_test"
    assert_chunks_join_to(list(dmt22.io.iter_chunks(path, step_us=30_000)), pick)
    assert_chunks_join_to(list(dmt22.io.iter_chunks(path, chunk_events=2_500)), pick)
    kept = dmt22.filters.apply(dmt22.io.read(path))
    assert kept.equals(dmt22.filters.apply(pick))


def test_corrupt_aedat4_files_get_clear_errors(tmp_path: Path, pick: dmt22.Events) -> None:
    good = tmp_path / "good.aedat4"
    write_dv(good, pick[:2000], "LZ4")
    data = good.read_bytes()
    header_size = int.from_bytes(data[14:18], "little")
    first_packet = 18 + header_size
    cut = tmp_path / "cut.aedat4"
    cut.write_bytes(data[: first_packet + 20])
    # a file that ends inside its (only) packet: no complete packet, a warning, not an error
    with pytest.warns(
        dmt22.io.TruncatedFileWarning, match=rf"last 20 bytes \(from byte {first_packet}\)"
    ):
        assert len(dmt22.io.read(cut)) == 0
    flipped = bytearray(data)
    flipped[first_packet + 8 : first_packet + 16] = b"\xff" * 8  # inside the LZ4 frame
    bad = tmp_path / "bad.aedat4"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(
        ValueError, match=rf"bad\.aedat4: at byte {first_packet}: cannot decompress"
    ):
        dmt22.io.read(bad)
    short = tmp_path / "short.aedat4"
    short.write_bytes(data[:16])
    with pytest.raises(ValueError, match=r"short\.aedat4: at byte 14"):
        dmt22.io.read(short)
    huge = bytearray(data)
    huge[first_packet + 4 : first_packet + 8] = (1 << 30).to_bytes(4, "little")
    (tmp_path / "huge.aedat4").write_bytes(bytes(huge))
    with pytest.raises(ValueError, match=rf"at byte {first_packet}: a packet of 1073741824 bytes"):
        dmt22.io.read(tmp_path / "huge.aedat4")
