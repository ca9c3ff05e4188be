"""Label files: class names or indices, optional header, overlaps and unknown classes rejected."""

from __future__ import annotations

from pathlib import Path

import pytest
from dmt22.labels import CLASSES, Segment, read_labels, write_labels
from helpers import EDAT24


def test_round_trip_and_index_labels(tmp_path: Path) -> None:
    segs = [Segment("Idle", 0, 100), Segment("PickUp", 100, 250), Segment("Screw", 300, 400)]
    path = tmp_path / "l.csv"
    write_labels(path, segs)
    assert read_labels(path) == segs
    path.write_text("4,0,100\n0,100,250\n")  # no header, indices
    assert [s.label for s in read_labels(path)] == ["Idle", "PickUp"]
    assert CLASSES == ("PickUp", "Place", "Screw", "Hold", "Idle")


def test_edat24_label_files_with_a_default_label() -> None:
    segs = read_labels(EDAT24 / "pick_example_labels.csv", default_label="PickUp")
    assert segs == [Segment("PickUp", 293578046, 294982374)]
    with pytest.raises(ValueError, match="without a label"):
        read_labels(EDAT24 / "pick_example_labels.csv")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("label,start_us,end_us\nPickUp,0,100\nPlace,50,200\n", r"l\.csv: the segment of line 3"),
        ("Wave,0,100\n", r"l\.csv:1: unknown class 'Wave'"),
        ("7,0,100\n", r"class index 7 is not in 0\.\.4"),
        ("Hold,100,100\n", r"end_us 100 is not after start_us 100"),
        ("Hold,abc,100\n", "must be integers"),
        ("Hold,1,2,3\n", "expected label,start_us,end_us"),
    ],
)
def test_bad_label_files(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "l.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_labels(path)
