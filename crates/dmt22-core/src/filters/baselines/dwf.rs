//! The double-window filter (DWF) of Guo & Delbruck (TPAMI 2022), after jAER's
//! `DoubleWindowFilter`, and its single-window variant (FWF).
//!
//! The filter keeps no map of the sensor: only the addresses of the last few events, in two
//! FIFOs of `window_len / 2` addresses each, one of events it kept (signal) and one of events it
//! removed (noise). An event is supported by a stored address at L1 (city-block) distance
//! `< dis_thr_px`; it is kept when at least `k` stored addresses of both FIFOs together support
//! it. A kept event enters the signal FIFO, a removed one the noise FIFO, each pushing out its
//! oldest address. Timestamps play no part (the windows are counted in events).
//!
//! Where jAER is particular, this follows it: the first `window_len` events of a stream are
//! removed while the windows fill, and the first `window_len / 2` of them seed the signal FIFO
//! (jAER writes the rest into slots double mode never reads). Where jAER has an artefact, this
//! does not: jAER's empty slots hold address (-1, -1), which supports events near the corner
//! (0, 0); here an empty slot supports nothing. With `double_window = false` (FWF) there is one
//! FIFO of `window_len` addresses into which every event goes, kept or not.
//!
//! Two kernels decide alike: the fast one (fixed SIMD lanes, `dis_thr_px >= 1`: on x86-64
//! `dwf/sse2.rs`, SSE2 or, where the CPU has it, AVX2, for DWF window_len <= 38 and FWF <= 39;
//! elsewhere the portable `dwf/lanes.rs`, for up to 40 addresses in both windows together), and
//! the general one here for the rest.

#[cfg_attr(target_arch = "x86_64", allow(dead_code))] // x86-64 runs it in the tests only
mod lanes;
#[cfg(target_arch = "x86_64")]
mod sse2;

use crate::error::{Error, Result};
use crate::events::Events;
#[cfg(not(target_arch = "x86_64"))]
use lanes::Lanes;
#[cfg(target_arch = "x86_64")]
use sse2::Lanes;

/// DWF parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DwfConfig {
    /// Total window length in events, 1..=[`MAX_WINDOW`] (default 36, E-MLB's setting; jAER's
    /// current default is 512). Split in two halves in double mode (`max(window_len / 2, 1)` each).
    pub window_len: usize,
    /// Support distance: a stored address supports an event at L1 distance `< dis_thr_px`
    /// pixels (jAER's `disThr`, strict). 0..=65535 (0 removes everything after the fill).
    pub dis_thr_px: u32,
    /// Supporting addresses needed, >= 1 (jAER's `numMustBeCorrelated`, default 1).
    pub k: u32,
    /// Two windows (DWF, default) or one (FWF).
    pub double_window: bool,
}

impl Default for DwfConfig {
    fn default() -> Self {
        Self { window_len: 36, dis_thr_px: 9, k: 1, double_window: true }
    }
}

/// The longest window accepted (the per-event work grows with it).
pub const MAX_WINDOW: usize = 4096;

/// One FIFO of event addresses, as a ring (the decision counts addresses, so order inside the
/// window does not matter; the ring drops the oldest like jAER's shift). Only the first `valid`
/// slots hold addresses: an empty slot supports nothing.
#[derive(Clone, Debug)]
struct Window {
    x: Vec<u16>,
    y: Vec<u16>,
    head: usize,
    valid: usize,
}

impl Window {
    fn new(len: usize) -> Self {
        Self { x: vec![0; len], y: vec![0; len], head: 0, valid: 0 }
    }

    fn clear(&mut self) {
        self.head = 0;
        self.valid = 0;
    }

    /// Addresses at L1 distance `< thr` from `(x, y)`. In u16 lanes, branch-free, so it
    /// vectorises: `|a - b|` is `sat(a - b) | sat(b - a)` and the saturating sum of the two
    /// distances stays `>= thr` whenever the true sum is (`thr <= 65535`).
    #[inline]
    fn support(&self, x: u16, y: u16, thr: u16) -> u32 {
        let (wx, wy) = (&self.x[..self.valid], &self.y[..self.valid]);
        let mut n = 0u32;
        for (&a, &b) in wx.iter().zip(wy) {
            let dx = a.saturating_sub(x) | x.saturating_sub(a);
            let dy = b.saturating_sub(y) | y.saturating_sub(b);
            n += u32::from(dx.saturating_add(dy) < thr);
        }
        n
    }

    #[inline]
    fn push(&mut self, x: u16, y: u16) {
        self.x[self.head] = x;
        self.y[self.head] = y;
        self.head = if self.head + 1 == self.x.len() { 0 } else { self.head + 1 };
        self.valid = (self.valid + 1).min(self.x.len());
    }
}

/// DWF state: the two windows and how many events of the fill phase have been seen (general
/// kernel), or the fast kernel's lanes when the windows fit them.
#[derive(Clone, Debug)]
pub struct Dwf {
    config: DwfConfig,
    signal: Window,
    noise: Window,
    filled: usize,
    lanes: Option<Box<Lanes>>,
}

impl Dwf {
    /// Errors on a window length outside 1..=[`MAX_WINDOW`], `k = 0` or `dis_thr_px > 65535`.
    pub fn new(config: DwfConfig) -> Result<Self> {
        if !(1..=MAX_WINDOW).contains(&config.window_len) {
            return Err(Error::InvalidConfig {
                name: "window_len",
                reason: format!("must be 1..={MAX_WINDOW} events, got {}", config.window_len),
            });
        }
        if config.k == 0 {
            return Err(Error::InvalidConfig { name: "k", reason: "must be >= 1, got 0".into() });
        }
        if config.dis_thr_px > 65_535 {
            return Err(Error::InvalidConfig {
                name: "dis_thr_px",
                reason: format!("must be 0..=65535 pixels, got {}", config.dis_thr_px),
            });
        }
        let half = if config.double_window { (config.window_len / 2).max(1) } else { config.window_len };
        let noise = if config.double_window { half } else { 0 };
        let lanes = Lanes::new(&config, half, noise).map(Box::new);
        let (half, noise) = if lanes.is_some() { (0, 0) } else { (half, noise) };
        Ok(Self { config, signal: Window::new(half), noise: Window::new(noise), filled: 0, lanes })
    }

    /// The general kernel even where the fast one applies (to test one against the other).
    #[cfg(test)]
    fn general(config: DwfConfig) -> Self {
        let mut f = Self::new(config).unwrap();
        let half = if config.double_window { (config.window_len / 2).max(1) } else { config.window_len };
        let noise = if config.double_window { half } else { 0 };
        (f.signal, f.noise, f.lanes) = (Window::new(half), Window::new(noise), None);
        f
    }

    /// Empty both windows and start a new fill phase.
    pub fn reset(&mut self) {
        self.signal.clear();
        self.noise.clear();
        self.filled = 0;
        if let Some(l) = &mut self.lanes {
            l.reset();
        }
    }

    /// Decide `events` (already validated) into `keep`, updating the windows.
    pub(crate) fn run(&mut self, events: Events<'_>, keep: &mut [bool]) {
        if let Some(l) = &mut self.lanes {
            return l.run(events.x(), events.y(), keep);
        }
        let c = self.config;
        let thr = c.dis_thr_px as u16; // checked <= 65535 in new()
        for (i, (&x, &y)) in events.x().iter().zip(events.y()).enumerate() {
            if self.filled < c.window_len {
                // fill phase: removed; the first slots of the signal window take the addresses
                if self.filled < self.signal.x.len() {
                    self.signal.push(x, y);
                }
                self.filled += 1;
                keep[i] = false;
                continue;
            }
            let mut support = self.signal.support(x, y, thr);
            if c.double_window && support < c.k {
                support += self.noise.support(x, y, thr);
            }
            let kept = support >= c.k;
            keep[i] = kept;
            if kept || !c.double_window {
                self.signal.push(x, y);
            } else {
                self.noise.push(x, y);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(config: DwfConfig, x: &[u16], y: &[u16]) -> Vec<bool> {
        let t: Vec<i64> = (0..x.len() as i64).collect();
        let p = vec![true; x.len()];
        let ev = Events::new(x, y, &t, &p, 100, 100).unwrap();
        let mut f = Dwf::new(config).unwrap();
        let mut keep = vec![false; x.len()];
        f.run(ev, &mut keep);
        keep
    }

    #[test]
    fn fill_then_support_by_distance() {
        let c = DwfConfig { window_len: 2, dis_thr_px: 3, k: 1, double_window: true };
        // fill: 2 events removed, the first seeds the signal window (1 slot)
        // (11,10): distance 1 from (10,10) -> kept, enters signal window
        // (50,50): far -> removed, enters noise window; (52,50): distance 2 from the noise slot
        // -> kept; (55,50): distance 3 from (52,50) is not < 3 -> removed
        let m = mask(c, &[10, 90, 11, 50, 52, 55], &[10, 90, 10, 50, 50, 50]);
        assert_eq!(m, vec![false, false, true, false, true, false]);
    }

    #[test]
    fn empty_slots_support_nothing() {
        let c = DwfConfig { window_len: 1, dis_thr_px: 50, k: 1, double_window: true };
        // after the fill (one event at (99,99)) the noise window is empty, not (-1,-1)
        assert_eq!(mask(c, &[99, 0], &[99, 0]), vec![false, false]);
    }

    #[test]
    fn k_counts_both_windows_and_fwf_pushes_everything() {
        let c = DwfConfig { window_len: 4, dis_thr_px: 2, k: 2, double_window: true };
        // fill (0,0),(1,1),(50,50),(60,60): signal window = (0,0),(1,1)
        let m = mask(c, &[0, 1, 50, 60, 0, 30, 31], &[0, 1, 50, 60, 1, 30, 30]);
        // (0,1): 2 supports -> kept; (30,30): removed; (31,30): 1 support from noise -> removed
        assert_eq!(m, vec![false, false, false, false, true, false, false]);
        let f = DwfConfig { window_len: 2, dis_thr_px: 2, k: 1, double_window: false };
        assert_eq!(mask(f, &[0, 40, 41, 0], &[0, 40, 40, 0]), vec![false, false, true, false]);
    }

    /// A seeded stream of `n` events on a `side` x `side` sensor: a cluster near a random
    /// walk, uniform noise, and the far corners (the crate's seeded generator).
    fn stream(n: usize, side: u16, seed: u64) -> (Vec<u16>, Vec<u16>) {
        let mut rng = crate::synth::rng::Rng::new(seed);
        let mut next = move || rng.next_u64();
        let (mut cx, mut cy) = (i64::from(side) / 2, i64::from(side) / 2);
        let (mut x, mut y) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let max = i64::from(side) - 1;
        for _ in 0..n {
            let r = next();
            cx = (cx + (r % 3) as i64 - 1).clamp(0, max);
            cy = (cy + ((r >> 2) % 3) as i64 - 1).clamp(0, max);
            let (a, b) = match (r >> 8) % 10 {
                0..=5 => (cx + ((r >> 16) % 9) as i64 - 4, cy + ((r >> 24) % 9) as i64 - 4),
                6..=8 => (((r >> 32) % u64::from(side)) as i64, ((r >> 48) % u64::from(side)) as i64),
                _ => (max * ((r >> 40) & 1) as i64, max * ((r >> 41) & 1) as i64),
            };
            x.push(a.clamp(0, max) as u16);
            y.push(b.clamp(0, max) as u16);
        }
        (x, y)
    }

    /// Decisions of `f` on the stream cut into packets at `cuts`.
    fn run_cut(mut f: Dwf, x: &[u16], y: &[u16], side: u16, cuts: &[usize]) -> Vec<bool> {
        let t: Vec<i64> = (0..x.len() as i64).collect();
        let p = vec![true; x.len()];
        let mut keep = vec![false; x.len()];
        let mut bounds = vec![0];
        bounds.extend(cuts.iter().map(|&c| c.min(x.len())));
        bounds.push(x.len());
        bounds.sort_unstable();
        for w in bounds.windows(2) {
            let (a, b) = (w[0], w[1]);
            let ev = Events::new(&x[a..b], &y[a..b], &t[a..b], &p[a..b], side.into(), side.into()).unwrap();
            f.run(ev, &mut keep[a..b]);
        }
        keep
    }

    #[test]
    fn fast_kernel_equals_general_kernel() {
        let mut checked = 0;
        for (side, seed) in [(240u16, 1u64), (32, 2), (8192, 3)] {
            let (x, y) = stream(3000, side, seed);
            for window_len in (1..=72).chain([36, 128]) {
                for (double_window, k, thr) in [
                    (true, 1, 9),
                    (false, 1, 9),
                    (true, 2, 3),
                    (false, 3, 30),
                    (true, 1, 1),
                    (true, 4, 65_535),
                    (false, 1, 16_383),
                    (true, 1, 0),
                ] {
                    let c = DwfConfig { window_len, dis_thr_px: thr, k, double_window };
                    let fast = Dwf::new(c).unwrap();
                    let want = run_cut(Dwf::general(c), &x, &y, side, &[]);
                    let cuts = [window_len / 2, window_len + 1, 1000, 1001, 2500];
                    assert_eq!(run_cut(fast.clone(), &x, &y, side, &[]), want, "{c:?} side {side}");
                    assert_eq!(run_cut(fast, &x, &y, side, &cuts), want, "{c:?} side {side}, cut");
                    #[cfg(target_arch = "x86_64")]
                    {
                        // the SSE2 loops, where the CPU would run the AVX2 ones
                        let mut sse2 = Dwf::new(c).unwrap();
                        sse2.lanes = sse2.lanes.map(|l| Box::new(l.without_avx2()));
                        assert_eq!(run_cut(sse2, &x, &y, side, &cuts), want, "{c:?} side {side}, SSE2");
                    }
                    checked += usize::from(Dwf::new(c).unwrap().lanes.is_some());
                }
            }
        }
        assert!(checked > 600, "the fast kernel ran in {checked} cases");
    }

    /// The portable lane kernel (the fast one off x86-64) against the general one, so x86-64
    /// runs test it too.
    #[test]
    fn portable_kernel_equals_general_kernel() {
        let mut checked = 0;
        for (side, seed) in [(240u16, 4u64), (8192, 5)] {
            let (x, y) = stream(3000, side, seed);
            for window_len in [1, 2, 3, 9, 16, 17, 36, 40, 41] {
                for (double_window, k, thr) in
                    [(true, 1, 9), (false, 1, 9), (true, 2, 3), (false, 3, 30), (true, 4, 65_535)]
                {
                    let c = DwfConfig { window_len, dis_thr_px: thr, k, double_window };
                    let half = if double_window { (window_len / 2).max(1) } else { window_len };
                    let Some(mut fast) = lanes::Lanes::new(&c, half, if double_window { half } else { 0 })
                    else {
                        continue;
                    };
                    let want = run_cut(Dwf::general(c), &x, &y, side, &[]);
                    let mut got = vec![false; x.len()];
                    for (a, b) in [(0, window_len / 2), (window_len / 2, 1000), (1000, 1001), (1001, x.len())]
                    {
                        fast.run(&x[a..b], &y[a..b], &mut got[a..b]);
                    }
                    assert_eq!(got, want, "{c:?} side {side}");
                    checked += 1;
                }
            }
        }
        assert!(checked >= 80, "the portable kernel ran in {checked} cases");
    }

    #[test]
    fn default_runs_on_the_fast_kernel_and_reset_forgets() {
        let mut f = Dwf::new(DwfConfig::default()).unwrap();
        assert!(f.lanes.is_some());
        let (x, y) = stream(500, 240, 9);
        let first = run_cut(f.clone(), &x, &y, 240, &[]);
        let t: Vec<i64> = (0..x.len() as i64).collect();
        let p = vec![true; x.len()];
        let mut keep = vec![false; x.len()];
        f.run(Events::new(&x, &y, &t, &p, 240, 240).unwrap(), &mut keep);
        f.reset();
        f.run(Events::new(&x, &y, &t, &p, 240, 240).unwrap(), &mut keep);
        assert_eq!(keep, first);
        assert!(Dwf::new(DwfConfig { window_len: 200, ..DwfConfig::default() }).unwrap().lanes.is_none());
    }

    #[test]
    fn bad_parameters_are_named() {
        let d = DwfConfig::default();
        for (c, name) in [
            (DwfConfig { window_len: 0, ..d }, "window_len"),
            (DwfConfig { window_len: MAX_WINDOW + 1, ..d }, "window_len"),
            (DwfConfig { k: 0, ..d }, "k"),
            (DwfConfig { dis_thr_px: 70_000, ..d }, "dis_thr_px"),
        ] {
            assert!(matches!(Dwf::new(c), Err(Error::InvalidConfig { name: n, .. }) if n == name));
        }
    }
}
