"""Noise injection into real recordings, labelled, for scoring denoisers (DND21's protocol).

Guo & Delbruck (TPAMI 2022) score denoisers on real recordings by adding sensor-like noise
whose every event is known, then measuring how much of the recording is kept (TPR) and how much
of the added noise is removed (TNR). Two kinds are added, by the Rust noise generator of the
synthetic corpus (``dmt22_core::synth::noise``):

- leak: every pixel fires at its own Poisson rate, log-normal around `leak_hz` (Hz per pixel)
  with spread `leak_sigma` (sigma of ln rate; the default 0.23 is v2e's 0.1 decades), a share
  `leak_on_fraction` of them ON;
- shot: Poisson events at uniformly random pixels, `shot_hz` per pixel (so ``shot_hz * width *
  height`` events per second in all), either polarity.

The recording's own events are labelled signal (origin 0), leak 1, shot 2 (the codes of
:data:`dmt22.events.ORIGINS`). A real recording carries its own noise, which counts as signal
here: TPR is a lower bound of the signal a method keeps.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
import numpy.typing as npt

from dmt22 import _args, _core
from dmt22.errors import Dmt22Error
from dmt22.events import Events, EventsLike
from dmt22.synth.scene import NoiseRates

#: Origin codes written by :func:`inject_noise`.
SIGNAL, LEAK, SHOT = 0, 1, 2


@dataclass(frozen=True)
class Injected:
    """A recording with noise added: the merged events and one origin code per event."""

    events: Events
    origin: npt.NDArray[np.uint8]
    leak_hz: float
    shot_hz: float


def inject_noise(
    events: EventsLike,
    *,
    leak_hz: float = 0.2,
    shot_hz: float = 1.0,
    leak_sigma: float = 0.1 * math.log(10),
    leak_on_fraction: float = 0.75,
    seed: int = 0,
) -> Injected:
    """Add labelled leak and shot noise over the time span of `events`.

    Parameters
    ----------
    events : Events or anything :meth:`dmt22.Events.from_any` takes
        The recording (t in us).
    leak_hz, shot_hz : float
        Rates in Hz per pixel (>= 0). DND21 reports ~0.2 Hz leak and up to ~10 Hz shot noise
        per pixel in dim light; jAER's NoiseTesterFilter defaults to 0.3 and 5.
    leak_sigma : float
        Spread of the per-pixel leak rates (sigma of ln rate).
    leak_on_fraction : float
        Share of leak events that are ON (0..1).
    seed : int
        The noise is deterministic for a seed (0..2^64-1).

    Returns
    -------
    Injected
        Events in time order (the recording's own first among equal timestamps) with origin
        0 = recording, 1 = leak, 2 = shot.
    """
    ev = Events.from_any(events)
    for name, v in (("leak_hz", leak_hz), ("shot_hz", shot_hz), ("leak_sigma", leak_sigma)):
        _args.real(v, name, minimum=0)
    _args.real(leak_on_fraction, "leak_on_fraction", minimum=0, maximum=1)
    seed = _args.whole(seed, "seed", "u64")
    if len(ev) == 0:
        return Injected(ev, np.zeros(0, np.uint8), leak_hz, shot_hz)
    t0, t1 = int(ev.t[0]), int(ev.t[-1])
    if t1 - t0 >= _args.MAX_ABS_T:
        raise Dmt22Error(
            f"the events span {t1 - t0} us, more than the 2^62 us noise is added over; "
            "inject noise into shorter pieces of the recording"
        )
    # The corpus generator with every source off but leak and shot (its shot rate is per sensor).
    off = NoiseRates(**{f.name: 0 for f in fields(NoiseRates)})
    rates = replace(
        off,
        leak_hz=leak_hz,
        leak_sigma=leak_sigma,
        leak_on_fraction=leak_on_fraction,
        shot_hz=shot_hz * ev.width * ev.height,
    )
    noise = _core.synth_noise(
        width=ev.width, height=ev.height, duration_us=t1 - t0 + 1, seed=seed, **asdict(rates)
    )
    nt = noise["t"] + t0
    t = np.concatenate([ev.t, nt])
    order = np.argsort(t, kind="stable")
    origin = np.concatenate([np.zeros(len(ev), np.uint8), noise["origin"].astype(np.uint8)])
    merged = Events(
        np.concatenate([ev.x, noise["x"]])[order],
        np.concatenate([ev.y, noise["y"]])[order],
        t[order],
        np.concatenate([ev.p, noise["p"]])[order],
        ev.width,
        ev.height,
    )
    return Injected(merged, origin[order], leak_hz, shot_hz)
