//! The fast DWF kernel on x86-64: the lane kernel of `lanes.rs` written with SSE2 intrinsics
//! (SSE2 is part of the x86-64 baseline, so every x86-64 CPU runs it), so the hot loop is the
//! instructions chosen here rather than what LLVM makes of portable lane loops. Same windows
//! (up to [`MAX_LANES`] addresses in both together), same decisions; `dwf.rs` tests both
//! kernels against the general one.
//!
//! What it does differently from `lanes.rs`, each measured on the criterion bench (see
//! `docs/denoising.md`):
//! - **Movemask, not a sum.** The per-lane test gives a bit mask of the lanes that do *not*
//!   support (`packs` + `pmovmskb`, one `u64`); the lane the pending event overwrites is taken
//!   out with one `bts`, and `k = 1` (the default) is `mask != all lanes`: no horizontal add,
//!   no store of the lane masks and no load of one lane back.
//! - **No decision-dependent address.** The pending event is written into both candidate lanes
//!   (signal head, noise head) with masks picked from a table by the decision, so no store or
//!   load address waits for a decision (one decision-dependent write was measured 0.83x).
//! - **Ring heads as lane indices** advanced through a 64-entry next-lane table.
//! - **FWF, `k = 1` and the register count are const parameters**, so FWF has one write and no
//!   noise head, and `k = 1` needs no popcount (baseline x86-64 has no `popcnt`).

use std::arch::x86_64::{
    __m128i, _mm_add_epi16, _mm_and_si128, _mm_cmpeq_epi16, _mm_cmpgt_epi16, _mm_extract_epi16,
    _mm_max_epi16, _mm_movemask_epi8, _mm_packs_epi16, _mm_set1_epi16, _mm_setr_epi16, _mm_setzero_si128,
    _mm_sub_epi16, _mm_xor_si128,
};

use super::DwfConfig;
use super::lanes::{EMPTY, L, MAX_LANES, MAX_THR, MAX_V, rot};

// The SAFETY argument of `Lanes::run`: the target enables SSE2 at compile time.
const _: () = assert!(cfg!(target_feature = "sse2"), "x86-64 targets enable SSE2");

/// Registers held (a power of two, so a masked register index needs no bounds check); the
/// first `V <= MAX_V` are tested, the rest stay empty.
const REGS: usize = 8;

type Lane = [i16; L];

/// Fast DWF state: the windows' rotated addresses (`u = x + y`, `v = x - y`, empty slots
/// [`EMPTY`]), the ring heads and the fill count.
#[derive(Clone, Debug)]
pub(super) struct Lanes {
    u: [Lane; MAX_V],
    v: [Lane; MAX_V],
    /// Signal and noise window lengths (`hn = 0` for FWF).
    hs: usize,
    hn: usize,
    /// Next lane to overwrite in each ring (offsets inside the window).
    sh: usize,
    nh: usize,
    /// Events of the fill phase seen so far (up to `window_len`).
    filled: usize,
    window_len: usize,
    /// `thr - 1` biased by `0x8000`: `slot + (kk - addr)` is `(slot - addr + thr - 1) ^ 0x8000`.
    kk: i16,
    /// `(2 thr - 1) ^ 0x8000`, the biased bound: a lane supports when its biased distance is below.
    cb: i16,
    k: u32,
}

impl Lanes {
    /// The fast state for `config`, or `None` when the windows exceed [`MAX_LANES`] or
    /// `dis_thr_px` is 0 (the general kernel handles those).
    pub(super) fn new(config: &DwfConfig, hs: usize, hn: usize) -> Option<Self> {
        if hs + hn > MAX_LANES || config.dis_thr_px == 0 {
            return None;
        }
        let thr = config.dis_thr_px.min(MAX_THR) as i16;
        Some(Self {
            u: [[EMPTY; L]; MAX_V],
            v: [[EMPTY; L]; MAX_V],
            hs,
            hn,
            sh: 0,
            nh: 0,
            filled: 0,
            window_len: config.window_len,
            kk: (thr - 1) ^ i16::MIN,
            cb: (2 * thr - 1) ^ i16::MIN,
            k: config.k,
        })
    }

    pub(super) fn reset(&mut self) {
        (self.u, self.v) = ([[EMPTY; L]; MAX_V], [[EMPTY; L]; MAX_V]);
        (self.sh, self.nh, self.filled) = (0, 0, 0);
    }

    /// Decide `x`, `y` (coordinates < 8192) into `keep`, updating the windows.
    #[allow(unsafe_code)]
    pub(super) fn run(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        // SAFETY: `run_sse2` only needs SSE2, which every x86-64 target enables at compile time
        // (asserted above), so the CPU running this code has it.
        unsafe { self.run_sse2(x, y, keep) }
    }

    #[target_feature(enable = "sse2")]
    fn run_sse2(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        let empty = _mm_set1_epi16(EMPTY);
        let mut u: [__m128i; REGS] = std::array::from_fn(|c| self.u.get(c).map_or(empty, |a| load(a)));
        let mut v: [__m128i; REGS] = std::array::from_fn(|c| self.v.get(c).map_or(empty, |a| load(a)));
        self.run_regs(&mut u, &mut v, x, y, keep);
        for c in 0..MAX_V {
            (self.u[c], self.v[c]) = (store(u[c]), store(v[c]));
        }
    }

    /// The fill phase, then the kernel for this window shape.
    #[inline]
    #[target_feature(enable = "sse2")]
    fn run_regs(
        &mut self,
        u: &mut [__m128i; REGS],
        v: &mut [__m128i; REGS],
        x: &[u16],
        y: &[u16],
        keep: &mut [bool],
    ) {
        let n = x.len().min(y.len()).min(keep.len());
        let (x, y, keep) = (&x[..n], &y[..n], &mut keep[..n]);
        let mut i = 0;
        // fill phase: removed; the first `hs` addresses seed the signal window
        let hot = onehots();
        while self.filled < self.window_len && i < n {
            if self.filled < self.hs {
                let (a, b) = rot(x[i], y[i]);
                let r = (self.filled / L) & (REGS - 1);
                blend(&mut u[r], &mut v[r], _mm_set1_epi16(a), _mm_set1_epi16(b), hot[self.filled % L]);
                self.sh = (self.filled + 1) % self.hs;
            }
            keep[i] = false;
            self.filled += 1;
            i += 1;
        }
        if i == n {
            return;
        }
        let (x, y, keep) = (&x[i..], &y[i..], &mut keep[i..]);
        match ((self.hs + self.hn).div_ceil(L) <= 2, self.hn == 0, self.k == 1) {
            (true, true, true) => self.run_v::<2, true, true>(u, v, x, y, keep),
            (true, true, false) => self.run_v::<2, true, false>(u, v, x, y, keep),
            (true, false, true) => self.run_v::<2, false, true>(u, v, x, y, keep),
            (true, false, false) => self.run_v::<2, false, false>(u, v, x, y, keep),
            (false, true, true) => self.run_v::<MAX_V, true, true>(u, v, x, y, keep),
            (false, true, false) => self.run_v::<MAX_V, true, false>(u, v, x, y, keep),
            (false, false, true) => self.run_v::<MAX_V, false, true>(u, v, x, y, keep),
            (false, false, false) => self.run_v::<MAX_V, false, false>(u, v, x, y, keep),
        }
    }

    /// The kernel after the fill phase on the first `V` registers (`V * L >= hs + hn`), FWF
    /// when `SINGLE`, `k = 1` when `K1`. `xs` is not empty.
    ///
    /// One event of look-ahead, as in `lanes.rs`: event `i` is tested against the windows as
    /// they were before event `i - 1` went in; the lane `i - 1` will overwrite is taken out of
    /// the count and `i - 1` itself is tested against `i` in scalar (`near`).
    #[inline]
    #[target_feature(enable = "sse2")]
    fn run_v<const V: usize, const SINGLE: bool, const K1: bool>(
        &mut self,
        u_regs: &mut [__m128i; REGS],
        v_regs: &mut [__m128i; REGS],
        xs: &[u16],
        ys: &[u16],
        keep: &mut [bool],
    ) {
        let (hs, hn, kk, cb, k) = (self.hs, self.hn.max(1), self.kk, self.cb, self.k);
        let (cbm1, kkv) = (_mm_set1_epi16(cb - 1), _mm_set1_epi16(kk));
        let (hot, zero) = (onehots(), _mm_setzero_si128());
        // write masks by decision t (pending event kept): wm[16 t + l] for the signal head in
        // lane l of its register, wm[16 t + 8 + l] for the noise head
        let wm: [__m128i; 32] =
            std::array::from_fn(|i| if (i >> 4 == 1) != ((i >> 3) & 1 == 1) { hot[i & 7] } else { zero });
        // the next lane of each ring
        let next: [u8; 64] = std::array::from_fn(|l| {
            let n = l + 1;
            let n = if l < hs {
                if n == hs { 0 } else { n }
            } else if n >= hs + hn {
                hs
            } else {
                n
            };
            n as u8 // < MAX_LANES
        });
        let all = u64::MAX >> (64 - V * L);
        let lanes = (V * L) as u32;
        // `far`: the lanes that do not support, the overwritten one included
        let decide = |far: u64, near: bool| -> bool {
            if K1 { near | (far != all) } else { lanes - far.count_ones() + u32::from(near) >= k }
        };
        let (mut u, mut v) = (*u_regs, *v_regs);
        // the first event of the call: nothing pending
        let (mut pa, mut pb) = rot(xs[0], ys[0]);
        let (mut pku, mut pkv) = (_mm_set1_epi16(kk.wrapping_sub(pa)), _mm_set1_epi16(kk.wrapping_sub(pb)));
        let mut pkept = decide(far_lanes::<V>(&u, &v, pku, pkv, cbm1), false);
        keep[0] = pkept;
        // the lanes the next kept and the next removed event overwrite
        let (mut cs, mut cn) = (self.sh, hs + self.nh);
        for ((&x, &y), out) in xs[1..].iter().zip(&ys[1..]).zip(&mut keep[1..]) {
            let (a, b) = rot(x, y);
            let (ea, eb) = (kk.wrapping_sub(a), kk.wrapping_sub(b));
            let (ku, kv) = (_mm_set1_epi16(ea), _mm_set1_epi16(eb));
            let far = far_lanes::<V>(&u, &v, ku, kv, cbm1);
            let near = pa.wrapping_add(ea).max(pb.wrapping_add(eb)) < cb;
            let to_signal = SINGLE || pkept;
            let slot = if to_signal { cs } else { cn };
            let kept = decide(far | 1u64.wrapping_shl(slot as u32), near);
            *out = kept;
            // push the pending event (its raw address is kk minus its offset) into both heads,
            // the head it does not go to with an all-zero mask
            let (wa, wb) = (_mm_sub_epi16(kkv, pku), _mm_sub_epi16(kkv, pkv));
            let r = (cs / L) & (REGS - 1);
            if SINGLE {
                blend(&mut u[r], &mut v[r], wa, wb, hot[cs % L]);
                cs = usize::from(next[cs & 63]);
            } else {
                let t = usize::from(to_signal) << 4;
                blend(&mut u[r], &mut v[r], wa, wb, wm[(t | (cs % L)) & 31]);
                let r = (cn / L) & (REGS - 1);
                blend(&mut u[r], &mut v[r], wa, wb, wm[(t | 8 | (cn % L)) & 31]);
                let (ns, nn) = (usize::from(next[cs & 63]), usize::from(next[cn & 63]));
                (cs, cn) = if to_signal { (ns, cn) } else { (cs, nn) };
            }
            (pa, pb, pku, pkv, pkept) = (a, b, ku, kv, kept);
        }
        // push the last pending event, so no event is pending between calls
        let to_signal = SINGLE || pkept;
        let slot = if to_signal { cs } else { cn };
        let r = (slot / L) & (REGS - 1);
        blend(&mut u[r], &mut v[r], _mm_set1_epi16(pa), _mm_set1_epi16(pb), hot[slot % L]);
        if to_signal {
            cs = usize::from(next[cs & 63]);
        } else {
            cn = usize::from(next[cn & 63]);
        }
        (*u_regs, *v_regs, self.sh, self.nh) = (u, v, cs, cn - hs);
    }
}

/// Bit `l` set where lane `l` of the first `V` registers does not support the event with
/// biased offsets `ku`, `kv` (`max(u + ku, v + kv) > cb - 1`); no bits past `V * L`.
#[inline]
#[target_feature(enable = "sse2")]
fn far_lanes<const V: usize>(
    u: &[__m128i; REGS],
    v: &[__m128i; REGS],
    ku: __m128i,
    kv: __m128i,
    cbm1: __m128i,
) -> u64 {
    let far: [__m128i; V] = std::array::from_fn(|c| {
        _mm_cmpgt_epi16(_mm_max_epi16(_mm_add_epi16(u[c], ku), _mm_add_epi16(v[c], kv)), cbm1)
    });
    let mut bits = 0u64;
    let mut c = 0;
    while c < V {
        let hi = if c + 1 < V { far[c + 1] } else { far[c] };
        bits |= u64::from(_mm_movemask_epi8(_mm_packs_epi16(far[c], hi)) as u16) << (L * c);
        c += 2;
    }
    bits & (u64::MAX >> (64 - V * L))
}

/// `hot[l]`: -1 in lane `l`, 0 elsewhere.
#[inline]
#[target_feature(enable = "sse2")]
fn onehots() -> [__m128i; L] {
    let idx = _mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7);
    std::array::from_fn(|l| _mm_cmpeq_epi16(idx, _mm_set1_epi16(l as i16)))
}

/// Write `(a, b)` (broadcast) into the lanes of `u`, `v` where `m` is -1.
#[inline]
#[target_feature(enable = "sse2")]
fn blend(u: &mut __m128i, v: &mut __m128i, a: __m128i, b: __m128i, m: __m128i) {
    *u = _mm_xor_si128(*u, _mm_and_si128(_mm_xor_si128(*u, a), m));
    *v = _mm_xor_si128(*v, _mm_and_si128(_mm_xor_si128(*v, b), m));
}

#[inline]
#[target_feature(enable = "sse2")]
fn load(a: &Lane) -> __m128i {
    _mm_setr_epi16(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])
}

#[inline]
#[target_feature(enable = "sse2")]
fn store(r: __m128i) -> Lane {
    [
        _mm_extract_epi16::<0>(r) as i16,
        _mm_extract_epi16::<1>(r) as i16,
        _mm_extract_epi16::<2>(r) as i16,
        _mm_extract_epi16::<3>(r) as i16,
        _mm_extract_epi16::<4>(r) as i16,
        _mm_extract_epi16::<5>(r) as i16,
        _mm_extract_epi16::<6>(r) as i16,
        _mm_extract_epi16::<7>(r) as i16,
    ]
}
