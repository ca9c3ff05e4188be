//! The fast DWF kernel, portable: both windows in fixed lanes of `i16`, tested branch-free so
//! LLVM vectorises it (8 lanes per 128-bit register), for windows of up to [`MAX_LANES`]
//! addresses in both together (DWF window_len <= 41, FWF <= 40). x86-64 runs `sse2.rs` instead
//! (the same lane test in intrinsics, with a free lane per ring); this one runs on other
//! targets, and in the tests everywhere.
//! Decides exactly as the general kernel in `dwf.rs` (whose tests compare the two).
//!
//! Three tricks, each exact for sensors of at most 8192 pixels a side:
//! - **Rotated coordinates.** A slot stores `u = x + y`, `v = x - y`; then the L1 distance is
//!   `max(|du|, |dv|)`, and `|d| < thr` is `d + thr - 1 < 2 thr - 1` unsigned, which is one
//!   wrapping add and one signed compare after a `0x8000` bias. Both coordinates at once:
//!   `max(du', dv') < c`, so a slot costs an add, an add, a max and a compare.
//! - **Empty slots** hold `u = v = EMPTY`, far from every address, so no lane is masked.
//! - **One event of look-ahead.** Event `i` is tested against the windows as they were before
//!   event `i - 1` went in: the lane that `i - 1` will overwrite is taken out of the count (it is
//!   one of two lanes, the signal head or the noise head, whichever `i - 1`'s decision picks),
//!   and the pair `(i - 1, i)` is tested in scalar. Event `i`'s lane work then does not wait
//!   for `i - 1`'s decision, and the decision chain is a few scalar operations.
//!
//! The windows are rings (the decision counts addresses, so order inside a window does not
//! matter): signal in lanes `0..hs`, noise in `hs..hs + hn`. Between calls no event is pending.

use super::DwfConfig;

/// Addresses per SIMD register (128-bit SSE2, `i16`).
pub(super) const L: usize = 8;
/// Registers the longest fast window uses (at 8, LLVM vectorised the lane loops across
/// registers with gathers, slower than the general kernel).
pub(super) const MAX_V: usize = 5;
/// Total addresses (both windows) the fast kernel holds; longer windows take the general one.
pub(super) const MAX_LANES: usize = L * MAX_V;
/// Rotated coordinate of an empty slot: `|EMPTY - u| >= 16384 > 16382 >= |u - u'|` for every
/// address `u = x + y` of a sensor up to 8192 x 8192, with no `i16` overflow.
pub(super) const EMPTY: i16 = -16384;
/// Distance thresholds above this behave as this one: every address supports (L1 <= 16382).
pub(super) const MAX_THR: u32 = 16_383;

type Lane = [i16; L];

/// One-hot lane masks: `ONEHOT[j][l] = -1` when `l == j`.
const ONEHOT: [Lane; L] = {
    let mut m = [[0i16; L]; L];
    let mut j = 0;
    while j < L {
        m[j][j] = -1;
        j += 1;
    }
    m
};

/// What both fast kernels hold (this one and `sse2.rs`) beside their ring heads: the windows'
/// rotated addresses (empty slots [`EMPTY`]), their lengths, the fill count and the biased
/// thresholds.
#[derive(Clone, Debug)]
pub(super) struct Rings {
    pub u: [Lane; MAX_V],
    pub v: [Lane; MAX_V],
    /// Signal and noise window lengths (`hn = 0` for FWF).
    pub hs: usize,
    pub hn: usize,
    /// Events of the fill phase seen so far (up to `window_len`).
    pub filled: usize,
    pub window_len: usize,
    /// `thr - 1` biased by `0x8000`: `slot + (kk - addr)` is `(slot - addr + thr - 1) ^ 0x8000`.
    pub kk: i16,
    /// `(2 thr - 1) ^ 0x8000`, the biased bound: a lane supports when its biased distance is below.
    pub cb: i16,
    pub k: u32,
}

impl Rings {
    /// Empty windows of `hs` and `hn` addresses for `config` (`dis_thr_px > 0`).
    pub(super) fn new(config: &DwfConfig, hs: usize, hn: usize) -> Self {
        let thr = config.dis_thr_px.min(MAX_THR) as i16;
        Self {
            u: [[EMPTY; L]; MAX_V],
            v: [[EMPTY; L]; MAX_V],
            hs,
            hn,
            filled: 0,
            window_len: config.window_len,
            kk: (thr - 1) ^ i16::MIN,
            cb: (2 * thr - 1) ^ i16::MIN,
            k: config.k,
        }
    }

    /// Empty the windows and restart the fill phase.
    pub(super) fn clear(&mut self) {
        (self.u, self.v, self.filled) = ([[EMPTY; L]; MAX_V], [[EMPTY; L]; MAX_V], 0);
    }
}

/// Fast DWF state: the windows and the ring heads.
#[derive(Clone, Debug)]
pub(super) struct Lanes {
    rings: Rings,
    /// Next lane to overwrite in each ring (offsets inside the window).
    sh: usize,
    nh: usize,
}

/// Rotated coordinates of a pixel (`x, y < 8192`).
#[inline(always)]
pub(super) fn rot(x: u16, y: u16) -> (i16, i16) {
    let (x, y) = (x as i16, y as i16);
    (x + y, x - y)
}

impl Lanes {
    /// The fast state for `config`, or `None` when the windows exceed [`MAX_LANES`] or
    /// `dis_thr_px` is 0 (the general kernel handles those).
    pub(super) fn new(config: &DwfConfig, hs: usize, hn: usize) -> Option<Self> {
        if hs + hn > MAX_LANES || config.dis_thr_px == 0 {
            return None;
        }
        Some(Self { rings: Rings::new(config, hs, hn), sh: 0, nh: 0 })
    }

    pub(super) fn reset(&mut self) {
        self.rings.clear();
        (self.sh, self.nh) = (0, 0);
    }

    /// Decide `x`, `y` (equal lengths, coordinates < 8192) into `keep`, updating the windows.
    pub(super) fn run(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        match (self.rings.hs + self.rings.hn).div_ceil(L) {
            0..=2 => self.run_v::<2>(x, y, keep),
            _ => self.run_v::<MAX_V>(x, y, keep),
        }
    }

    /// Write a rotated address into lane `slot`.
    #[inline(always)]
    fn put(&mut self, slot: usize, (a, b): (i16, i16)) {
        if let (Some(uc), Some(vc)) = (self.rings.u.get_mut(slot / L), self.rings.v.get_mut(slot / L)) {
            (uc[slot % L], vc[slot % L]) = (a, b);
        }
    }

    /// Advance the signal (`to_signal`) or noise ring head after a push.
    #[inline(always)]
    fn advance(&mut self, to_signal: bool) {
        let sn = self.sh + usize::from(to_signal);
        self.sh = if sn == self.rings.hs { 0 } else { sn };
        let nn = self.nh + usize::from(!to_signal);
        self.nh = if nn == self.rings.hn.max(1) { 0 } else { nn };
    }

    /// The kernel on the first `V` registers (`V * L >= hs + hn`; the rest stay empty).
    fn run_v<const V: usize>(&mut self, xs: &[u16], ys: &[u16], keep: &mut [bool]) {
        let n = xs.len().min(ys.len()).min(keep.len());
        let mut i = 0;
        // fill phase: removed; the first `hs` addresses seed the signal window
        while self.rings.filled < self.rings.window_len && i < n {
            if self.rings.filled < self.rings.hs {
                self.put(self.rings.filled, rot(xs[i], ys[i]));
                self.sh = (self.rings.filled + 1) % self.rings.hs;
            }
            keep[i] = false;
            self.rings.filled += 1;
            i += 1;
        }
        if i == n {
            return;
        }
        let (hs, single, kk, cb) = (self.rings.hs, self.rings.hn == 0, self.rings.kk, self.rings.cb);
        let k = i32::try_from(self.rings.k).unwrap_or(i32::MAX);
        let (Some(u), Some(v)) = (self.rings.u.first_chunk::<V>(), self.rings.v.first_chunk::<V>()) else {
            return; // V <= MAX_V by `run`
        };
        let (mut u, mut v) = (*u, *v);
        // the first event of the call: nothing pending
        let (mut pa, mut pb) = rot(xs[i], ys[i]);
        let (_, tot) = supports(&u, &v, &[kk.wrapping_sub(pa); L], &[kk.wrapping_sub(pb); L], cb);
        let mut pkept = i32::from(tot) >= k;
        keep[i] = pkept;
        let (mut pav, mut pbv) = ([pa; L], [pb; L]);
        let (mut sh, mut nh) = (self.sh, self.nh);
        let last = V * L - 1;
        for ((&x, &y), out) in xs[i + 1..n].iter().zip(&ys[i + 1..n]).zip(&mut keep[i + 1..n]) {
            let (a, b) = rot(x, y);
            let (av, bv) = ([a; L], [b; L]);
            let ku: Lane = std::array::from_fn(|l| kk.wrapping_sub(av[l]));
            let kv: Lane = std::array::from_fn(|l| kk.wrapping_sub(bv[l]));
            let (mask, tot) = supports(&u, &v, &ku, &kv, cb);
            let flat = mask.as_flattened();
            // the pending event against this one
            let near = pa.wrapping_add(ku[0]).max(pb.wrapping_add(kv[0])) < cb;
            // the pending event overwrites lane cs (kept) or cn (removed); both are known now
            let (cs, cn) = (sh.min(last), (hs + nh).min(last));
            let sup_s = i32::from(tot) + i32::from(flat[cs]) + i32::from(near);
            let sup_n = i32::from(tot) + i32::from(flat[cn]) + i32::from(near);
            let to_signal = pkept | single;
            // logic on bools, not a select, so LLVM emits no branch on the decision
            let kept = (to_signal & (sup_s >= k)) | (!to_signal & (sup_n >= k));
            *out = kept;
            // push the pending event: both candidate lanes, one with an all-zero mask
            let ks = -i16::from(to_signal);
            for (slot, on) in [(cs, ks), (cn, !ks)] {
                let hot = &ONEHOT[slot % L];
                if let (Some(uc), Some(vc)) = (u.get_mut(slot / L), v.get_mut(slot / L)) {
                    for l in 0..L {
                        let m = hot[l] & on;
                        uc[l] ^= (uc[l] ^ pav[l]) & m;
                        vc[l] ^= (vc[l] ^ pbv[l]) & m;
                    }
                }
            }
            let sn = sh + usize::from(to_signal);
            sh = if sn == hs { 0 } else { sn };
            let nn = nh + usize::from(!to_signal);
            nh = if nn == self.rings.hn.max(1) { 0 } else { nn };
            (pa, pb, pav, pbv, pkept) = (a, b, av, bv, kept);
        }
        // store the lanes and push the last pending event, so no event is pending between calls
        self.rings.u[..V].copy_from_slice(&u);
        self.rings.v[..V].copy_from_slice(&v);
        (self.sh, self.nh) = (sh, nh);
        let to_signal = pkept | single;
        self.put(if to_signal { self.sh } else { hs + self.nh }, (pa, pb));
        self.advance(to_signal);
    }
}

/// Per lane, -1 where the stored address supports the event (biased offsets `ku`, `kv`), and
/// minus the number of supporting lanes.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane loops over several arrays read as the SIMD they become
fn supports<const V: usize>(u: &[Lane; V], v: &[Lane; V], ku: &Lane, kv: &Lane, cb: i16) -> ([Lane; V], i16) {
    let mut mask = [[0i16; L]; V];
    let mut acc = [0i16; L];
    for c in 0..V {
        for l in 0..L {
            let du = u[c][l].wrapping_add(ku[l]);
            let dv = v[c][l].wrapping_add(kv[l]);
            let m = -i16::from(du.max(dv) < cb);
            mask[c][l] = m;
            acc[l] = acc[l].wrapping_add(m);
        }
    }
    let tot = acc.iter().fold(0i16, |s, &a| s.wrapping_add(a));
    (mask, tot.wrapping_neg())
}
