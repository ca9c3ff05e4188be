"""Every saved input of the Python-side fuzzers (fuzz/python/corpus/TARGET/) keeps the contract.

The atheris targets of fuzz/python/parsers.py take each file of their corpus folder: a seed
or a finding, which stays here as a regression case. A result or a ``dmt22.errors`` class
passes; anything else fails. Needs no atheris.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

FUZZ = Path(__file__).resolve().parents[1] / "fuzz" / "python"
_spec = importlib.util.spec_from_file_location("dmt22_fuzz_parsers", FUZZ / "parsers.py")
assert _spec is not None
assert _spec.loader is not None
parsers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(parsers)

INPUTS = sorted((FUZZ / "corpus").glob("*/*"))


def test_every_corpus_folder_is_a_target() -> None:
    folders = {p.name for p in (FUZZ / "corpus").iterdir()}
    assert folders == set(parsers.TARGETS)


@pytest.mark.parametrize("path", INPUTS, ids=[f"{p.parent.name}/{p.name}" for p in INPUTS])
def test_saved_input_keeps_the_contract(path: Path) -> None:
    from helpers import require

    if path.parent.name == "hdf5":
        require("h5py", "dmt22[h5]")
    if path.parent.name in ("ros1", "mcap"):
        require("rosbags", "dmt22[ros]")
    parsers.replay(path.parent.name, path.read_bytes())
