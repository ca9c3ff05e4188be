"""Errors in plain words: a sample of what users can get wrong, across formats and options,
each ending in a ``dmt22.errors`` class whose message carries no Rust debug text
(``Some("frames")``, ``Id(7)``, ``None``, a struct dump) and, for a bad file, its name.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import dmt22
import dmt22.cli
import pytest
from dmt22 import _core, errors
from dmt22.synth.inject import inject_noise

from tests import hostile_cases as hc

#: What Rust's Debug formatting leaves in a message.
DEBUG_TEXT = re.compile(
    r"\b(Some|None|Ok|Err|Id|Name)\(|\bNone\b|\w+ \{ \w+: |\\\"|\[\d+(, \d+)+\]"
)


def two_streams(path: Path) -> Path:
    """An AEDAT 4 file describing an event stream (0) and a frame stream (1, unnamed)."""
    xml = hc.stream_xml(240, 180).replace(
        "</node></node></dv>",
        '</node><node name="1" path="/outInfo/1/"><attr key="typeIdentifier" '
        'type="string">FRME</attr></node></node></dv>',
    )
    path.write_bytes(b"#!AER-DAT4.0\r\n" + hc.io_header(xml))
    return path


def cases(d: Path) -> dict[str, Callable[[], Any]]:
    aedat4 = hc.aedat4(d / "a.aedat4", 240, 180, [hc.framed(0, hc.event_packet([(1, 2, 3, True)]))])
    aedat2 = hc.aedat2(d / "a.aedat", [(hc.davis_address(300, 1, True), 5)])
    two = two_streams(d / "two.aedat4")
    npz = d / "e.npz"
    dmt22.io.write(npz, dmt22.Events([1], [1], [0], [True], 240, 180))
    (d / "noversion.raw").write_bytes(b"% geometry 10x10\n% end\n\x00\x00")
    (d / "size.raw").write_bytes(b"% evt 3.0\n% end\n")
    (d / "trigger.dat").write_bytes(b"% Version 2\n% Width 4\n% Height 4\n\x0e\x08")
    (d / "generic.es").write_bytes(b"Event Stream\x02\x00\x00\x00")
    (d / "v1.es").write_bytes(b"Event Stream\x01\x00\x00\x01")
    (d / "v9.es").write_bytes(b"Event Stream\x09\x00\x00\x01")
    (d / "junk.bin").write_bytes(b"\x00\x01junk" * 4)
    (d / "back.dat").write_bytes(
        b"% Version 2\n% Width 4\n% Height 4\n\x0c\x08" + struct.pack("<4I", 10, 0, 9, 0)
    )
    return {
        "aedat4 stream id missing": lambda: dmt22.io.read(aedat4, stream=7),
        "aedat4 stream name missing": lambda: dmt22.io.read(aedat4, stream="nope"),
        "aedat4 stream of frames": lambda: dmt22.io.read(two, stream=1),
        "aedat2 event outside": lambda: dmt22.io.read(aedat2),
        "aedat2 unknown chip": lambda: dmt22.io.read(aedat2, chip="DAVIS999"),
        "one side of the size": lambda: dmt22.io.read(d / "size.raw", width=10),
        "evt without version": lambda: dmt22.io.read(d / "noversion.raw"),
        "evt without size": lambda: dmt22.io.read(d / "size.raw"),
        "dat trigger type": lambda: dmt22.io.read(d / "trigger.dat"),
        "dat time backwards": lambda: dmt22.io.read(d / "back.dat"),
        "es generic": lambda: dmt22.io.read(d / "generic.es"),
        "es version 1 without a size": lambda: dmt22.io.read(d / "v1.es"),
        "es version 9": lambda: dmt22.io.read(d / "v9.es"),
        "libcaer_cmp code 6": lambda: _core.decode_libcaer_cmp(
            b"\x23\x61", 0, width=4, height=4, state=(0, 0, False), what="a.mcap: packet 3"
        ),
        "not a format": lambda: dmt22.io.read(d / "junk.bin"),
        "stream on npz": lambda: dmt22.io.read(npz, stream=0),
        "topic on AEDAT 4": lambda: dmt22.io.read(aedat4, topic="/dvs/events"),
        "bad noise rates": lambda: inject_noise(
            dmt22.Events([1], [1], [0], [True], 240, 180), leak_hz=-1.0
        ),
    }


@pytest.fixture
def sample(tmp_path: Path) -> dict[str, Callable[[], Any]]:
    return cases(tmp_path)


def test_every_sampled_error_is_a_dmt22_error_in_plain_words(
    sample: dict[str, Callable[[], Any]],
) -> None:
    seen = {}
    for name, call in sample.items():
        with pytest.raises(Exception) as info:  # noqa: PT011 (each case's class is checked below)
            call()
        e = info.value
        text = str(e)
        seen[name] = text
        assert isinstance(e, errors.Dmt22Error | FileNotFoundError), (name, type(e), text)
        assert not DEBUG_TEXT.search(text), (name, text)
    assert "with id 7" in seen["aedat4 stream id missing"]
    assert 'named "nope"' in seen["aedat4 stream name missing"]
    assert "stream 1 (unnamed) holds FRME" in seen["aedat4 stream of frames"]
    assert "external trigger" in seen["dat trigger type"]
    assert "got width 10 without a height" in seen["one side of the size"]
    assert "Event Stream 1 DVS file stores no sensor size" in seen["es version 1 without a size"]
    assert "version 9.0.0 is not one dmt22 reads (1.x, 2.x)" in seen["es version 9"]
    assert "a.mcap: packet 3: at byte 0: libcaer_cmp word 0x6123" in seen["libcaer_cmp code 6"]


def test_info_names_what_it_skipped_in_the_formats_own_terms(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = two_streams(tmp_path / "two.aedat4")
    events = hc.framed(0, hc.event_packet([(1, 2, 3, True), (2, 4, 5, False)]))
    path.write_bytes(path.read_bytes() + hc.framed(1, b"\x00" * 16) + events)
    assert dmt22.cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "1 packets of other streams: FRME frames" in out
    es = tmp_path / "atis.es"
    head = b"Event Stream\x02\x00\x00\x02" + struct.pack("<HH", 8, 8)
    es.write_bytes(head + bytes([1 << 2 | 1, 1, 0, 1, 0, 2 << 2 | 2, 2, 0, 2, 0]))
    assert dmt22.cli.main(["info", str(es)]) == 0
    out = capsys.readouterr().out
    assert "1 ATIS threshold crossings" in out
    assert "events           1" in out
