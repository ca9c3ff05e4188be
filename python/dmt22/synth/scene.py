"""The synthetic DMT22-like corpus, the project's built-in default data.

Design notes: docs/design.md, Data; The synthetic corpus.

Five subjects (subject 5 left-handed, recorded with the right-sided setup and the mirrored
left-sided one), three objects each with its scripted sequence of primitives, four takes:
72 recordings of about 25 s at 240 x 180. Each recording is a choreography of a hand, its
forearm and the object it carries, rendered into events by the Rust core (per-pixel contrast
thresholds with mismatch, a refractory period), plus DAVIS-like noise; every event carries its
origin (signal, leak, shot, hot, burst, flicker) so filters can be scored.

Calibrated against EDAT24 by ``benches/calibrate_synth.py`` (docs/corpus.md); the default
corpus's hand is an untextured shape, so its motion gives fewer events than a real hand. With
``benches=N`` the corpus is drawn on N varied benches (:mod:`dmt22.synth.bench`), each with a
hand that has fingers, skin texture and shading.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core, io
from dmt22._atomic import atomic_output, atomic_text
from dmt22._paths import real_folder
from dmt22._schema import MANIFEST
from dmt22.errors import Dmt22Error, LimitError, utf8_name
from dmt22.events import ORIGINS, Events
from dmt22.labels import CLASSES, Segment, write_labels
from dmt22.synth.bench import Bench, view

#: Version of the generator, written into the manifest; bump when the output changes.
GENERATOR_VERSION = "1"
OBJECTS: tuple[str, ...] = ("wii_remote", "hard_disk_drive", "screwdriver")
SETUPS: tuple[str, ...] = ("right", "left")
WIDTH, HEIGHT = 240, 180
STEP_US = 1000
#: Largest factor of a subject's speed or hand size.
MAX_SCALE = 100.0
#: Bytes of the choreography per 1 ms step (16 float32 shape parameters).
_STEP_BYTES = 16 * 4
#: Longest recording (s): its choreography is at most ``DEFAULT_MAX_BYTES`` (about 4.7 h).
MAX_DURATION_S = _core.DEFAULT_MAX_BYTES // _STEP_BYTES * STEP_US / 1e6
#: Mean contrast threshold of the synthetic sensor (log intensity).
THRESHOLD = 0.15

#: The scripted primitives of each object: (primitive, part handled).
SCRIPTS: dict[str, tuple[tuple[str, str], ...]] = {
    # the paper's Fig. 7, 13 steps
    "wii_remote": (
        ("Idle", ""),
        ("Hold", "screwdriver"),
        ("PickUp", "screwdriver"),
        ("Screw", "screwdriver"),
        ("Screw", "screwdriver"),
        ("Place", "screwdriver"),
        ("PickUp", "battery"),
        ("Place", "battery"),
        ("PickUp", "battery2"),
        ("Place", "battery2"),
        ("PickUp", "back_cover"),
        ("Place", "back_cover"),
        ("Idle", ""),
    ),
    "hard_disk_drive": (
        ("Idle", ""),
        ("PickUp", "top_cover"),
        ("Place", "top_cover"),
        ("Hold", "top_cover"),
        ("PickUp", "screwdriver"),
        ("Screw", "screwdriver"),
        ("Screw", "screwdriver"),
        ("Screw", "screwdriver"),
        ("Place", "screwdriver"),
        ("Idle", ""),
    ),
    "screwdriver": (
        ("Idle", ""),
        ("PickUp", "battery_pack"),
        ("Place", "battery_pack"),
        ("PickUp", "bit"),
        ("Place", "bit"),
        ("Hold", "body"),
        ("Screw", "body"),
        ("PickUp", "body"),
        ("Place", "body"),
        ("Idle", ""),
    ),
}

#: Nominal durations (s) of each primitive before the script is stretched to the recording.
_BASE_S = {"Idle": 2.0, "PickUp": 1.7, "Place": 1.7, "Screw": 2.4, "Hold": 1.6}
#: Part sizes: half width, half height (px).
_PARTS = {
    "screwdriver": (16.0, 3.5),
    "battery": (9.0, 4.0),
    "battery2": (9.0, 4.0),
    "back_cover": (14.0, 7.0),
    "top_cover": (18.0, 12.0),
    "battery_pack": (11.0, 7.0),
    "bit": (6.0, 2.0),
    "body": (15.0, 6.0),
}


@dataclass(frozen=True)
class Subject:
    """How one subject moves: speed, hand size, where they reach, how much they tremble."""

    index: int
    left_handed: bool
    speed: float
    hand_scale: float
    offset: tuple[float, float]
    tremor_px: float

    def __post_init__(self) -> None:
        """Check the fields (Dmt22Error naming one): a speed or hand of 0 would divide by 0."""
        _args.whole(self.index, "index", "u32")
        _args.switch(self.left_handed, "left_handed")
        _args.real(self.speed, "speed", above=0, maximum=MAX_SCALE)
        _args.real(self.hand_scale, "hand_scale", above=0, maximum=MAX_SCALE)
        _args.real(self.tremor_px, "tremor_px", minimum=0, maximum=WIDTH)
        if not isinstance(self.offset, (tuple, list)) or len(self.offset) != 2:
            raise Dmt22Error(f"offset must be (dx, dy) in pixels, got {self.offset!r:.60}")
        for v in self.offset:
            _args.real(v, "offset", minimum=-WIDTH, maximum=WIDTH)

    @classmethod
    def make(cls, index: int, rng: np.random.Generator) -> Subject:
        """Draw subject `index` (1-based; subject 5 is left-handed) from `rng`."""
        return cls(
            index=index,
            left_handed=index == 5,
            speed=float(rng.uniform(0.8, 1.25)),
            hand_scale=float(rng.uniform(0.85, 1.15)),
            offset=(float(rng.uniform(-8, 8)), float(rng.uniform(-6, 6))),
            tremor_px=float(rng.uniform(0.25, 0.6)),
        )


@dataclass
class NoiseRates:
    """Noise of the sensor (see dmt22_core::synth::noise); defaults close to EDAT24."""

    leak_hz: float = 0.06
    leak_sigma: float = 1.7
    leak_on_fraction: float = 0.75
    shot_hz: float = 1500.0
    hot_pixels: int = 6
    hot_hz_min: float = 40.0
    hot_hz_max: float = 220.0
    burst_events: int = 20_000
    burst_us: int = 150_000
    flicker_hz: float = 150.0


@dataclass
class Recording:
    """One synthetic recording: events, per-event origin codes, labels, and how it was made."""

    events: Events
    origin: npt.NDArray[np.uint8]
    labels: list[Segment]
    meta: dict[str, Any] = field(default_factory=dict)


#: Most scripted primitives of one object (the wii remote's), and so the shortest recording (s)
#: that gives each its own 1 ms step: a label segment is never empty.
_MOST_PRIMITIVES = max(len(script) for script in SCRIPTS.values())
MIN_DURATION_S = _MOST_PRIMITIVES * STEP_US / 1e6


def _min_jerk(u: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return u**3 * (10 - 15 * u + 6 * u**2)


def _locations(
    setup: str, subject: Subject, bench: Bench | None = None
) -> dict[str, tuple[float, float]]:
    dx, dy = subject.offset
    right = {
        "home": (205.0, 150.0),
        "assembly": (112.0 + dx, 95.0 + dy),
        "screwdriver": (200.0 + dx, 45.0),
        "battery": (185.0, 70.0 + dy),
        "battery2": (205.0, 75.0 + dy),
        "back_cover": (190.0 + dx, 105.0),
        "top_cover": (195.0 + dx, 60.0 + dy),
        "battery_pack": (200.0, 95.0 + dy),
        "bit": (185.0 + dx, 40.0),
        "body": (112.0 + dx, 95.0 + dy),
    }
    if bench is not None:
        moves = {**bench.moves, "body": bench.moves["assembly"]}
        moved = {k: (x + moves[k][0], y + moves[k][1]) for k, (x, y) in right.items()}
        right = moved
    if setup == "left":
        return {k: (WIDTH - 1 - x, y) for k, (x, y) in right.items()}
    return right


def _durations(
    script: tuple[tuple[str, str], ...],
    subject: Subject,
    duration_s: float,
    rng: np.random.Generator,
) -> list[float]:
    raw = [_BASE_S[p] / subject.speed * float(rng.uniform(0.85, 1.15)) for p, _ in script]
    scale = duration_s / sum(raw)
    return [d * scale for d in raw]


def choreography(
    obj: str,
    subject: Subject,
    setup: str,
    duration_s: float,
    rng: np.random.Generator,
    bench: Bench | None = None,
) -> tuple[npt.NDArray[np.float32], list[Segment]]:
    """Shape parameters per 1 ms step (steps x 16, see ``_core.synth_render``) and labels.

    On a `bench` (None: the paper's bench) the layout is moved, the palm points away from the
    forearm (so its fingers do), the bench's speed shortens or lengthens the reaches and
    quickens or slows screwing and tremor, and an idle hand drifts slowly (0.5-2 px at
    0.05-0.3 Hz per axis); the camera is applied by the caller.
    """
    script = SCRIPTS[obj]
    places = _locations(setup, subject, bench)
    # how fast the subject moves on this bench: the share of a PickUp/Place spent reaching
    pace = 1.0 if bench is None else bench.speed
    reach = 0.75 if bench is None else float(np.clip(0.75 / pace, 0.45, 0.95))
    durations = _durations(script, subject, duration_s, rng)
    steps = round(duration_s * 1e6 / STEP_US)
    shapes = np.zeros((steps, 16), np.float32)
    size = subject.hand_scale * (1.0 if bench is None else bench.hand_size)
    a, b = 17.0 * size, 12.0 * size
    arm_end = (WIDTH + 40.0, HEIGHT + 40.0) if setup == "right" else (-40.0, HEIGHT + 40.0)
    pos = np.array(places["home"], float)
    carrying = ""
    labels: list[Segment] = []
    k0 = 0
    for i, ((primitive, part), dur) in enumerate(zip(script, durations, strict=True)):
        # at least one step per primitive, leaving one for each after it (check_duration)
        left = len(script) - 1 - i
        k1 = steps if not left else min(steps - left, k0 + max(1, round(dur * 1e6 / STEP_US)))
        n = k1 - k0
        tt = np.arange(n) * STEP_US / 1e6
        u = np.arange(n) / max(n - 1, 1)
        xy = np.repeat(pos[None, :], n, axis=0)
        theta = np.full(n, -0.5 if setup == "right" else 0.5)
        if primitive in ("PickUp", "Place"):
            target = np.array(places["assembly" if primitive == "Place" else part], float)
            if primitive == "Place":
                target += rng.uniform(-5, 5, 2)
            move = _min_jerk(np.clip(u / reach, 0, 1))[:, None]
            xy = pos + (target - pos) * move
            pos = target
        if bench is not None:
            # the palm's axis from the forearm's far end to the hand: the fingers point ahead
            theta = np.arctan2(xy[:, 1] - arm_end[1], xy[:, 0] - arm_end[0])
        if primitive == "Screw":
            f = float(rng.uniform(1.6, 2.4)) * pace
            theta = theta + 0.5 * np.sin(2 * math.pi * f * tt)
        elif primitive == "Idle" and bench is not None:
            # a resting hand is not frozen: it drifts by a pixel or two over seconds
            amp, hz = rng.uniform(0.5, 2.0, 2), rng.uniform(0.05, 0.3, 2)
            phase = rng.uniform(0, 2 * math.pi, 2)
            xy = xy + amp * np.sin(2 * math.pi * hz * tt[:, None] + phase)
        elif primitive == "Hold":
            f = float(rng.uniform(6, 9)) * pace
            xy = xy + subject.tremor_px * np.stack(
                [np.sin(2 * math.pi * f * tt), np.cos(2 * math.pi * f * 1.3 * tt)], axis=1
            )
        s = shapes[k0:k1]
        s[:, 0:2] = xy
        s[:, 2], s[:, 3], s[:, 4] = a, b, theta
        s[:, 5:7] = xy
        s[:, 7], s[:, 8], s[:, 9] = arm_end[0], arm_end[1], 0.6 * b
        if primitive == "PickUp":
            grasp = int(0.8 * n)
            _carry(s[grasp:], part, theta[grasp:])
            carrying = part
        elif primitive == "Place":
            release = int(0.85 * n)
            _carry(s[:release], carrying, theta[:release])
            carrying = ""
        elif carrying:
            _carry(s, carrying, theta)
        labels.append(Segment(primitive, k0 * STEP_US, k1 * STEP_US))
        k0 = k1
    return shapes, labels


def _carry(s: npt.NDArray[np.float32], part: str, theta: npt.NDArray[np.float64]) -> None:
    """Draw `part` in the hand: centred a little ahead of the palm, turning with it."""
    if not part or len(s) == 0:
        return
    hw, hh = _PARTS.get(part, (10.0, 5.0))
    s[:, 10] = s[:, 0] - 0.6 * s[:, 2] * np.cos(theta)
    s[:, 11] = s[:, 1] - 0.6 * s[:, 2] * np.sin(theta)
    s[:, 12], s[:, 13], s[:, 14], s[:, 15] = hw, hh, theta, 1.0


def check_duration(duration_s: float) -> float:
    """Return a recording's duration (s) if finite, at least ``MIN_DURATION_S``, at most the max.

    Dmt22Error for a duration that is not a finite number > 0 or is too short to give each
    scripted primitive one 1 ms step (``MIN_DURATION_S``: a label segment is never empty),
    LimitError past ``MAX_DURATION_S``.
    """
    d = _args.real(duration_s, "duration_s", above=0)
    if round(d * 1e6 / STEP_US) < _MOST_PRIMITIVES:
        raise Dmt22Error(
            f"duration_s {d:g} s is too short: at least {MIN_DURATION_S:g} s, one "
            f"{STEP_US // 1000} ms step for each of an object's {_MOST_PRIMITIVES} primitives"
        )
    if d > MAX_DURATION_S:
        steps = round(d * 1e6 / STEP_US)
        raise LimitError(
            f"duration_s {d:g} s is over the limit of {MAX_DURATION_S:g} s (its choreography "
            f"would take {steps * _STEP_BYTES} bytes); make shorter recordings",
            what="synthetic recording",
            size=steps * _STEP_BYTES,
            limit=_core.DEFAULT_MAX_BYTES,
        )
    return d


def make_recording(
    subject: Subject,
    setup: str,
    obj: str,
    take: int,
    *,
    seed: int,
    duration_s: float = 25.0,
    noise: NoiseRates | None = None,
    bench: Bench | None = None,
) -> Recording:
    """Generate one recording; deterministic for (seed, subject, setup, object, take, bench).

    `bench` None is the paper's bench (the default corpus); a :class:`Bench` brings its layout,
    camera, looks, sensor and (unless `noise` is given) its noise rates. Raises Dmt22Error
    naming the argument for an unknown setup or object, a take or seed that is not a whole
    number >= 0 (seed < 2^64), or a duration that is not finite and > 0; LimitError for one
    over ``MAX_DURATION_S``, before anything is allocated.
    """
    if not isinstance(subject, Subject):
        raise Dmt22Error(f"subject must be a Subject, got {type(subject).__name__}")
    _args.choice(setup, "setup", SETUPS)
    _args.choice(obj, "obj", OBJECTS)
    _args.whole(take, "take", "u32")
    _args.whole(seed, "seed", "u64")
    check_duration(duration_s)
    key = [seed, subject.index, SETUPS.index(setup), OBJECTS.index(obj), take]
    if bench is not None:
        key.append(bench.index)
    rng = np.random.default_rng(key)
    shapes, labels = choreography(obj, subject, setup, duration_s, rng, bench)
    render_seed, noise_seed = (int(v) for v in rng.integers(0, 2**63, 2))
    if bench is None:
        look: dict[str, Any] = {
            "threshold": THRESHOLD,
            "threshold_sigma": 0.12,
            "refractory_us": 200,
            "bench": 80.0,
            "hand": 190.0,
            "object": 35.0,
        }
    else:
        view(shapes, bench, WIDTH, HEIGHT)
        look = bench.render_options()
    signal = _core.synth_render(
        shapes.ravel(), 0, width=WIDTH, height=HEIGHT, step_us=STEP_US, seed=render_seed, **look
    )
    rates = noise or (NoiseRates() if bench is None else NoiseRates(**bench.noise))
    noisy = _core.synth_noise(
        width=WIDTH,
        height=HEIGHT,
        duration_us=int(duration_s * 1e6),
        seed=noise_seed,
        **asdict(rates),
    )
    t = np.concatenate([signal["t"], noisy["t"]])
    order = np.argsort(t, kind="stable")
    cols = {k: np.concatenate([signal[k], noisy[k]])[order] for k in ("x", "y", "p", "origin")}
    events = Events(cols["x"], cols["y"], t[order], cols["p"], WIDTH, HEIGHT)
    meta = {
        "subject": subject.index,
        "setup": setup,
        "object": obj,
        "take": take,
        "seed": seed,
        "duration_s": duration_s,
        "events": len(events),
    }
    if bench is not None:
        meta["bench"] = bench.index
    return Recording(events, cols["origin"].astype(np.uint8), labels, meta)


def corpus_plan(subjects: int = 5, takes: int = 4) -> Iterator[tuple[int, str, str, int]]:
    """(subject, setup, object, take) of every recording: the last subject also left-sided."""
    for k in range(1, subjects + 1):
        setups = ("right", "left") if k == subjects else ("right",)
        for setup in setups:
            for obj in OBJECTS:
                for take in range(1, takes + 1):
                    yield k, setup, obj, take


def write_corpus(
    out: str | os.PathLike[str],
    *,
    subjects: int = 5,
    takes: int = 4,
    seed: int = 0,
    duration_s: float = 25.0,
    threads: int | None = None,
    format: str = "npz",
    progress: Callable[[int, int, str], None] | None = None,
    benches: int = 0,
) -> Path:
    """Write the corpus in the DMT22 layout; return its root.

    Files: ``subject<k>/<setup>/<object>_<take>.npz`` (with an ``origin`` column),
    ``..._labels.csv``, and ``corpus.json``.

    `benches` 0 is the paper's one bench (the default corpus). `benches` N >= 1 draws N varied
    benches (:class:`dmt22.synth.bench.Bench`), each with `subjects` subjects of its own
    (numbered on: bench b's subject j is subject ``(b - 1) * subjects + j``, its last one also
    left-sided); each recording's manifest entry names its ``bench``, and the manifest's
    ``benches`` holds every bench's parameters.

    Recordings are made on `threads` threads (default: all cores; the Rust renderer releases
    the GIL); the output does not depend on it. ``format="aedat2"`` writes jAER AEDAT 2.0
    recordings (``.aedat``, as DMT22's raw files) with the origins beside them in
    ``..._origin.npy``.

    The corpus is written whole or not at all: into a private folder inside `out`, its subject
    folders then moved into place (an old corpus's own ``subject<k>`` folders replaced whole)
    and ``corpus.json`` last, so a failed or interrupted run leaves `out` as it was and no
    manifest that describes other files. Every folder written into is a real one
    (:func:`dmt22._paths.real_folder`): a planted symlinked subject folder is refused before
    anything is written.
    """
    if format not in ("npz", "aedat2"):
        raise Dmt22Error(f"format must be 'npz' or 'aedat2', got {format!r}")
    _args.whole(benches, "benches", "u32")
    _args.whole(subjects, "subjects", "u32", minimum=1)
    _args.whole(takes, "takes", "u32", minimum=1)
    _args.whole(seed, "seed", "u64")
    check_duration(duration_s)
    if threads is not None:
        _args.threads(threads)
    root = Path(utf8_name(out))
    drawn: dict[int, Bench] = {}
    bench_of: dict[int, Bench | None] = {}
    if benches == 0:
        rng = np.random.default_rng([seed, 99])
        people = {k: Subject.make(k, rng) for k in range(1, subjects + 1)}
        if subjects >= 5:
            people[5] = Subject(**{**asdict(people[5]), "left_handed": True})
        plan = list(corpus_plan(subjects, takes))
        bench_of = dict.fromkeys(people)
    else:
        people, plan = {}, []
        for b in range(1, benches + 1):
            drawn[b] = bench = Bench.draw(b, seed)
            rng = np.random.default_rng([seed, 99, b])
            first = (b - 1) * subjects
            for j in range(1, subjects + 1):
                made = Subject.make(first + j, rng)
                people[first + j] = Subject(**{**asdict(made), "left_handed": j == subjects})
                bench_of[first + j] = bench
            plan += [(first + j, st, o, t) for j, st, o, t in corpus_plan(subjects, takes)]

    names = sorted({f"subject{k}" for k, *_ in plan})
    root.mkdir(parents=True, exist_ok=True)
    for name in names:  # before anything is written: no folder of root is a planted link
        real_folder(root, name)
    stage = Path(tempfile.mkdtemp(prefix=".dmt22-synth-", suffix=".part", dir=root))
    try:
        manifest = _write_recordings(
            stage, plan, people, bench_of, drawn, seed, duration_s, threads, format, progress
        )
        _place_corpus(stage, root, names, json.dumps(manifest, indent=1))
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return root


def _place_corpus(stage: Path, root: Path, names: list[str], manifest: str) -> None:
    """Move the finished corpus in `stage` into `root`: its subject folders, then corpus.json.

    The old ``corpus.json`` goes first and the new one comes last, so no manifest ever
    describes files it did not list; an old subject folder of the same name is replaced whole.
    """
    atomic_text(stage / MANIFEST, manifest)
    old = stage / "old"
    old.mkdir()
    there = [name for name in names if os.path.lexists(real_folder(root, name))]  # checked again
    if os.path.lexists(root / MANIFEST):
        os.unlink(root / MANIFEST)
    for name in names:
        if name in there:  # moved aside (a link in it moves as a link), removed with `stage`
            os.rename(root / name, old / name)
        os.rename(stage / name, root / name)
    os.replace(stage / MANIFEST, root / MANIFEST)


def _write_recordings(
    root: Path,
    plan: list[tuple[int, str, str, int]],
    people: dict[int, Subject],
    bench_of: dict[int, Bench | None],
    drawn: dict[int, Bench],
    seed: int,
    duration_s: float,
    threads: int | None,
    format: str,
    progress: Callable[[int, int, str], None] | None,
) -> dict[str, Any]:
    """Write every recording of `plan` under `root` (a fresh folder); return the manifest."""

    def one(item: tuple[int, str, str, int]) -> dict[str, Any]:
        k, setup, obj, take = item
        rec = make_recording(
            people[k], setup, obj, take, seed=seed, duration_s=duration_s, bench=bench_of[k]
        )
        folder = real_folder(root, f"subject{k}", setup, create=True)
        name = f"{obj}_{take}"
        base = f"subject{k}/{setup}/{name}"
        entry: dict[str, Any] = {**rec.meta, "labels": f"{base}_labels.csv"}
        if format == "npz":
            io.write(folder / f"{name}.npz", rec.events, extra={"origin": rec.origin})
            entry["path"] = f"{base}.npz"
        else:
            io.write(folder / f"{name}.aedat", rec.events)
            with atomic_output(folder / f"{name}_origin.npy") as f:
                np.save(f, rec.origin)
            entry.update(path=f"{base}.aedat", origin=f"{base}_origin.npy")
        write_labels(folder / f"{name}_labels.csv", rec.labels)
        return entry

    recordings = []
    with concurrent.futures.ThreadPoolExecutor(threads or os.cpu_count() or 1) as pool:
        for i, entry in enumerate(pool.map(one, plan)):
            recordings.append(entry)
            if progress is not None:
                progress(i + 1, len(plan), entry["path"])
    manifest = {
        "generator": "dmt22.synth",
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "sensor": [WIDTH, HEIGHT],
        "classes": list(CLASSES),
        "origins": list(ORIGINS),
        "objects": {o: [list(s) for s in SCRIPTS[o]] for o in OBJECTS},
        "subjects": {str(k): {**asdict(v)} for k, v in people.items()},
        "noise": asdict(NoiseRates()),
        "recordings": recordings,
    }
    if drawn:
        # each bench has its own noise: the manifest's noise is the benches'
        del manifest["noise"]
        manifest["benches"] = {str(b): v.to_dict() for b, v in drawn.items()}
    return manifest
