"""dmt22.learn.data: step windows from the feature cache, checked against Pipeline.steps.

Needs dmt22[train]; CI sets DMT22_REQUIRE_ALL=1 so a missing torch fails instead of skipping.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from dmt22 import io
from dmt22.labels import read_labels, step_labels
from dmt22.learn.corpus import CachedSteps, FeatureStore, discover, folds
from helpers import require

torch = require("torch", "dmt22[train]")

from dmt22.learn.config import TrainConfig
from dmt22.learn.data import CorpusWindows, StepWindows, normalisation, tile

pytestmark = pytest.mark.torch


def in_memory_normalisation(train: list[np.ndarray], kind: str) -> tuple[np.ndarray, np.ndarray]:
    """The oracle: (mean, std) of features held in memory, per feature (ROI) or of one grey
    level over every frame (TBR), the std at least 1e-3."""
    if kind == "roi":
        x = np.concatenate(train).astype(np.float64)
        return x.mean(axis=0), np.maximum(x.std(axis=0), 1e-3)
    grey = np.concatenate([f.reshape(-1) for f in train]).astype(np.float64)
    return np.array([grey.mean()]), np.array([max(grey.std(), 1e-3)])


def _reference(corpus: Path, rec_id: str, ds: CorpusWindows) -> tuple[np.ndarray, np.ndarray]:
    """Features and labels of a recording straight from Pipeline.steps (no cache)."""
    rec = {r.id: r for r in discover(corpus)}[rec_id]
    pipe = ds.pipeline
    times, feats = pipe.steps(io.read(rec.path))
    return feats, step_labels(times, pipe.step_us, read_labels(rec.labels))


@pytest.mark.parametrize("method", ["rn-roi", "lrcn-tbr"])
def test_windows_equal_pipeline_steps(tiny_corpus: Path, tmp_path: Path, method: str) -> None:
    length = 40
    ds = CorpusWindows(
        tiny_corpus,
        "test",
        fold="seed0",
        method=method,
        protocol="s5-right",
        repeats=1,
        window_steps=length,
        cache=tmp_path / "cache",
    )
    assert ds.split == "test"
    assert [s.id for s, m in ds.sources] == list(ds.fold.test)
    assert not any(m for _, m in ds.sources)  # no mirrors outside the train split by default
    pipe = ds.pipeline
    assert pipe.mean  # learned on the training split
    mean, std = np.asarray(pipe.mean, np.float32), np.asarray(pipe.std, np.float32)
    if pipe.kind == "tbr":
        mean, std = mean[0], std[0]
    covered: dict[int, int] = {}
    for k in range(len(ds)):
        i, start = ds.windows[k]
        x, y = ds[k]
        assert x.dtype == torch.float32
        assert y.dtype == torch.int64
        assert tuple(x.shape) == (length, *pipe.feature_shape)
        feats, labels = _reference(tiny_corpus, ds.sources[i][0].id, ds)
        n = len(feats[start : start + length])
        got = x[:n].numpy() * std + mean
        if pipe.kind == "tbr":
            np.testing.assert_array_equal(np.rint(got).astype(np.uint8), feats[start : start + n])
        else:
            np.testing.assert_allclose(got, feats[start : start + n], rtol=1e-5, atol=1e-3)
        np.testing.assert_array_equal(y[:n].numpy(), labels[start : start + n])
        # padding past the end: zeros, ignored label
        assert (x[n:] == 0).all()
        assert (y[n:] == -1).all()
        covered[i] = covered.get(i, 0) + n
    # the windows tile every recording exactly once
    for i, (steps, _) in enumerate(ds.sources):
        assert covered[i] == len(steps)


def test_features_are_memory_mapped(tiny_corpus: Path, tmp_path: Path) -> None:
    ds = CorpusWindows(
        tiny_corpus, "val", method="lrcn-tbr", protocol="loso", fold=1, cache=tmp_path / "c"
    )
    steps = ds.sources[0][0]
    assert isinstance(steps, CachedSteps)
    assert isinstance(steps.features, np.memmap)
    assert (steps.folder / "features.npy").is_file()
    # a second dataset over the same cache makes no new entry
    before = sorted(p.name for p in (tmp_path / "c").iterdir())
    CorpusWindows(
        tiny_corpus, "train", method="lrcn-tbr", protocol="loso", fold=1, cache=tmp_path / "c"
    )
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == before
    # and the in-memory load of the store reads the same entry
    rec = {r.id: r for r in discover(tiny_corpus)}[steps.id]
    mem = FeatureStore(ds.pipeline, tmp_path / "c").load(rec)
    np.testing.assert_array_equal(mem.features, np.asarray(steps.features))


def test_mirrored_train_split_and_normalisation(tiny_corpus: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(protocol="s5-left", repeats=1, window_steps=50)
    ds = CorpusWindows(tiny_corpus, "train", config=cfg, cache=tmp_path / "cache")
    n = len(ds.fold.train)
    assert [m for _, m in ds.sources] == [False] * n + [True] * n
    plain = [s.load().features for s, m in ds.sources if not m]
    mirrored = [s.load().features.copy() for s, m in ds.sources if m]
    for f in mirrored:
        f[:, 0] = 239 - f[:, 0]
    mean, std = in_memory_normalisation(plain + mirrored, "roi")
    np.testing.assert_allclose(ds.pipeline.mean, mean, rtol=1e-6)
    np.testing.assert_allclose(ds.pipeline.std, std, rtol=1e-6)
    # a mirrored window's centre x is width - 1 - the plain window's
    half = len(ds) // 2
    x_plain, _ = ds[0]
    x_mirror, _ = ds[half]
    assert ds.windows[half][0] == ds.windows[0][0] + n
    sx = ds.pipeline.std[0]
    mx = ds.pipeline.mean[0]
    np.testing.assert_allclose(
        x_mirror[:, 0].numpy() * sx + mx, 239 - (x_plain[:, 0].numpy() * sx + mx), atol=1e-3
    )
    # TBR: the streamed histogram equals the in-memory one
    tb = CorpusWindows(tiny_corpus, "val", config=cfg, method="lrcn-tbr", cache=tmp_path / "cache")
    srcs = [(s, False) for s, _ in tb.sources]
    got = normalisation(srcs, tb.pipeline)
    want = in_memory_normalisation([s.load().features for s, _ in srcs], "tbr")
    np.testing.assert_allclose(got, want)


def test_dataloader_with_workers(tiny_corpus: Path, tmp_path: Path) -> None:
    from torch.utils.data import DataLoader

    ds = CorpusWindows(
        tiny_corpus, "train", protocol="s5-right", repeats=1, window_steps=30, cache=tmp_path
    )
    pickle.loads(pickle.dumps(ds))  # crosses to worker processes
    a = list(DataLoader(ds, batch_size=4, num_workers=0))
    b = list(DataLoader(ds, batch_size=4, num_workers=2))
    assert len(a) == len(b) == -(-len(ds) // 4)
    for (xa, ya), (xb, yb) in zip(a, b, strict=True):
        assert torch.equal(xa, xb)
        assert torch.equal(ya, yb)


def test_bad_arguments(tiny_corpus: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="split must be one of"):
        CorpusWindows(tiny_corpus, "holdout", cache=tmp_path)
    with pytest.raises(ValueError, match="no fold 'subject9'"):
        CorpusWindows(tiny_corpus, "test", fold="subject9", cache=tmp_path)
    with pytest.raises(ValueError, match="folds 0-2"):
        CorpusWindows(tiny_corpus, "test", fold=3, cache=tmp_path)
    recs = discover(tiny_corpus)
    f = folds(recs, "loso")[0]
    ds = CorpusWindows(tiny_corpus, "test", fold=f.name, cache=tmp_path)
    with pytest.raises(ValueError, match="outside"):
        StepWindows(ds.sources, [(len(ds.sources), 0)], 8, ds.pipeline)
    with pytest.raises(ValueError, match=">= 1"):
        StepWindows(ds.sources, [], 0, ds.pipeline)
    with pytest.raises(ValueError, match="stride"):
        tile(ds.sources, 8, -1)


def test_packed_windows_equal_float_windows(tiny_corpus: Path, tmp_path: Path) -> None:
    """Bytes moved, unpacked per batch in the core: bit-equal to StepWindows's float items."""
    from dmt22.learn.data import PackedWindows, unpack_batch
    from torch.utils.data import DataLoader

    # 200 steps: longer than the 4 s recordings, so every window is padded past its end
    for length in (40, 200):
        ds = CorpusWindows(
            tiny_corpus,
            "train",
            method="lrcn-tbr",
            protocol="s5-right",
            repeats=1,
            window_steps=length,
            cache=tmp_path / "cache",
        )
        packed = PackedWindows(ds)
        x0, _, n0 = packed[0]
        assert x0.dtype == torch.uint8
        assert 0 < int(n0) <= length
        want = list(DataLoader(ds, batch_size=3))
        got = list(DataLoader(packed, batch_size=3))
        assert len(want) == len(got)
        padded = 0
        for (xw, yw), (xp, yp, n) in zip(want, got, strict=True):
            x = unpack_batch(xp, n, ds.pipeline)
            assert x.dtype == torch.float32
            assert torch.equal(x.view(torch.int32), xw.view(torch.int32))  # bit for bit
            assert torch.equal(yp, yw)
            padded += int((n < length).sum())
        assert padded > 0


def test_training_on_bytes_equals_training_on_floats(tiny_corpus: Path, tmp_path: Path) -> None:
    """LrcnTbr.forward_bytes (the first block fed bytes and made again in the backward pass,
    every convolution's backward a chunk of frames at a time) equals forward of the floats:
    the same logits, running statistics and gradients (the convolutions' weights and the first
    batch norm's summed over chunks), padding included."""
    from dmt22.learn import models
    from dmt22.learn.data import PackedWindows, unpack_batch
    from dmt22.learn.models import build
    from torch.utils.data import DataLoader

    ds = CorpusWindows(
        tiny_corpus,
        "train",
        method="lrcn-tbr",
        protocol="s5-right",
        repeats=1,
        window_steps=160,  # past the 4 s recordings' ends: padded
        cache=tmp_path / "cache",
    )
    x8, y, n = next(iter(DataLoader(PackedWindows(ds), batch_size=3)))
    assert (n < 160).any()
    pipe = ds.pipeline
    mean, std = (float(np.float32(v[0])) for v in (pipe.mean, pipe.std))
    grads, buffers = [], []
    for mode in ("floats", "bytes", "float64"):  # float64: the exact sums, to judge roundings
        torch.manual_seed(0)
        model = build("lrcn-tbr")
        model.train()
        if mode == "bytes":
            logits = model.forward_bytes(x8, n, mean, std)
        elif mode == "floats":
            logits = model(unpack_batch(x8, n, pipe))
        else:
            logits = model.double()(unpack_batch(x8, n, pipe).double())
        loss = torch.nn.functional.cross_entropy(
            logits.reshape(-1, logits.shape[-1]), y.reshape(-1), ignore_index=-1
        )
        loss.backward()
        grads.append((logits.detach(), [p.grad.clone() for p in model.parameters()]))
        buffers.append(model.state_dict())
    (la, ga), (lb, gb), (_, exact) = grads
    torch.testing.assert_close(la, lb, rtol=0, atol=0)
    for name, value in buffers[0].items():  # running statistics and batch counts included
        torch.testing.assert_close(buffers[1][name], value, rtol=0, atol=0, msg=name)
    names = [name for name, _ in model.named_parameters()]
    convs = {
        f"cnn.features.{k}"
        for k, m in enumerate(model.cnn.features)
        if isinstance(m, torch.nn.Conv2d)
    }
    assert len(convs) == 4
    assert len(x8) * 160 > models._CHUNK_FRAMES  # two chunks or more
    for name, a, b, e in zip(names, ga, gb, exact, strict=True):
        layer, kind = name.rsplit(".", 1)
        chunked = layer in convs or layer == "cnn.features.1"  # the first batch norm's too
        if not chunked:  # the input's gradient is the same frame by frame: bit for bit
            torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)
        elif kind == "weight" or layer == "cnn.features.1":
            # summed over chunks of frames: ~1 M float32 terms that nearly cancel (batch norm
            # follows), in another order than torch's: within 0.2 % of the exact sums (torch's
            # own float32 sums are within 0.3 % here)
            scale = float(e.abs().max())
            torch.testing.assert_close(b.double(), e, rtol=0, atol=2e-3 * scale, msg=name)
            torch.testing.assert_close(a.double(), e, rtol=0, atol=4e-3 * scale, msg=name)
        else:  # a bias before batch norm: its gradient is 0 but for rounding, both ways
            scale = float(ga[names.index(f"{layer}.weight")].abs().max())
            assert float(a.abs().max()) < 1e-2 * scale, name
            assert float(b.abs().max()) < 1e-2 * scale, name
