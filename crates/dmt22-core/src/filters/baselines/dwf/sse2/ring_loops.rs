//! The two ring loops of the fast DWF kernel, FWF and DWF, written once for every register
//! width: `ring_loops!` expands them inside an `impl Lanes` of a module that defines the
//! register type `Reg`, the lanes per register `L`, the registers held `REGS`, and the
//! width's `splat`, `far_lanes`, `blend` and `onehots` (`sse2.rs` for 128-bit registers,
//! `sse2/avx2.rs` for 256-bit ones). The names resolve where the macro is expanded.

/// `ring_loops!(rings, fwf, dwf, "target feature")`: the kernel after the fill phase (`rings`,
/// which picks the loop for the window shape) and its FWF and DWF loops, compiled for that
/// feature. The module also defines `TESTED`, the most registers a window shape tests.
macro_rules! ring_loops {
    ($rings:ident, $fwf:ident, $dwf:ident, $feature:literal) => {
        /// The loop for this window shape after the fill phase (`x` not empty, equal lengths).
        #[inline]
        #[target_feature(enable = $feature)]
        fn $rings(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
            let small = self.rings.hs + self.rings.hn + 2 <= 2 * L;
            match (small, self.rings.hn == 0, self.rings.k == 1) {
                (true, true, true) => self.$fwf::<2, true>(x, y, keep),
                (true, true, false) => self.$fwf::<2, false>(x, y, keep),
                (true, false, true) => self.$dwf::<2, true>(x, y, keep),
                (true, false, false) => self.$dwf::<2, false>(x, y, keep),
                (false, true, true) => self.$fwf::<TESTED, true>(x, y, keep),
                (false, true, false) => self.$fwf::<TESTED, false>(x, y, keep),
                (false, false, true) => self.$dwf::<TESTED, true>(x, y, keep),
                (false, false, false) => self.$dwf::<TESTED, false>(x, y, keep),
            }
        }

        /// FWF after the fill phase on the first `V` registers, `k = 1` when `K1`: each event is
        /// tested with the free lane left out, written into it, and the oldest lane becomes free.
        #[inline]
        #[target_feature(enable = $feature)]
        fn $fwf<const V: usize, const K1: bool>(&mut self, xs: &[u16], ys: &[u16], keep: &mut [bool]) {
            let (kk, k, cbm1) = (self.rings.kk, self.rings.k, splat(self.rings.cb - 1));
            let (hot, next) = (onehots(), self.next_lanes());
            let (all, lanes) = (u64::MAX >> (64 - V * L), (V * L) as u32);
            let (mut u, mut v) = load_regs(&self.rings);
            let mut fs = self.fs;
            for ((&x, &y), out) in xs.iter().zip(ys).zip(keep.iter_mut()) {
                let (a, b) = rot(x, y);
                let (ku, kv) = (splat(kk.wrapping_sub(a)), splat(kk.wrapping_sub(b)));
                let far = far_lanes::<V>(&u, &v, ku, kv, cbm1) | 1u64.wrapping_shl(fs as u32);
                *out = if K1 { far != all } else { lanes - far.count_ones() >= k };
                let r = (fs / L) & (REGS - 1);
                blend(&mut u[r], &mut v[r], splat(a), splat(b), hot[fs % L]);
                fs = usize::from(next[fs & 63]);
            }
            store_regs(&mut self.rings, &u, &v);
            self.fs = fs;
        }

        /// DWF after the fill phase on the first `V` registers, `k = 1` when `K1`. `xs` is not
        /// empty.
        ///
        /// Event `i` is tested against the rings before event `i - 1` (pending) is written: the
        /// free lanes and the lane `i - 1` evicts (the oldest of the ring its decision picks) are
        /// left out, and `i - 1` itself is tested against `i` in scalar (`near`). Then `i - 1` is
        /// written into both free lanes (lanes known since the decision of `i - 2`) and its ring's
        /// free lane moves on.
        #[inline]
        #[target_feature(enable = $feature)]
        fn $dwf<const V: usize, const K1: bool>(&mut self, xs: &[u16], ys: &[u16], keep: &mut [bool]) {
            let (kk, cb, k, cbm1) = (self.rings.kk, self.rings.cb, self.rings.k, splat(self.rings.cb - 1));
            let (hot, next) = (onehots(), self.next_lanes());
            let (all, lanes) = (u64::MAX >> (64 - V * L), (V * L) as u32);
            // `far`: the lanes that do not support or are left out
            let decide = |far: u64, near: bool| -> bool {
                if K1 { near | (far != all) } else { lanes - far.count_ones() + u32::from(near) >= k }
            };
            let bit = |lane: usize| 1u64.wrapping_shl(lane as u32);
            // `(a, b)` into the free lanes `fs` and `fnn` of the two rings
            let both_free = |u: &mut [Reg; REGS], v: &mut [Reg; REGS], a, b, fs: usize, fnn: usize| {
                let r = (fs / L) & (REGS - 1);
                blend(&mut u[r], &mut v[r], a, b, hot[fs % L]);
                let r = (fnn / L) & (REGS - 1);
                blend(&mut u[r], &mut v[r], a, b, hot[fnn % L]);
            };
            let (mut u, mut v) = load_regs(&self.rings);
            let (mut fs, mut fnn) = (self.fs, self.fn_);
            // the first event of the call: nothing pending
            let (mut pa, mut pb) = rot(xs[0], ys[0]);
            let (ku, kv) = (splat(kk.wrapping_sub(pa)), splat(kk.wrapping_sub(pb)));
            let mut pkept = decide(far_lanes::<V>(&u, &v, ku, kv, cbm1) | bit(fs) | bit(fnn), false);
            keep[0] = pkept;
            let (mut pwa, mut pwb) = (splat(pa), splat(pb));
            for ((&x, &y), out) in xs[1..].iter().zip(&ys[1..]).zip(&mut keep[1..]) {
                let (a, b) = rot(x, y);
                let (ea, eb) = (kk.wrapping_sub(a), kk.wrapping_sub(b));
                let far = far_lanes::<V>(&u, &v, splat(ea), splat(eb), cbm1);
                let near = pa.wrapping_add(ea).max(pb.wrapping_add(eb)) < cb;
                let (ns, nn) = (usize::from(next[fs & 63]), usize::from(next[fnn & 63]));
                let evicted = if pkept { ns } else { nn };
                let kept = decide(far | bit(fs) | bit(fnn) | bit(evicted), near);
                *out = kept;
                // the pending event into both free lanes; its ring's free lane moves on
                both_free(&mut u, &mut v, pwa, pwb, fs, fnn);
                (fs, fnn) = if pkept { (ns, fnn) } else { (fs, nn) };
                (pa, pb, pkept) = (a, b, kept);
                (pwa, pwb) = (splat(a), splat(b));
            }
            // write the last pending event, so no event is pending between calls
            both_free(&mut u, &mut v, pwa, pwb, fs, fnn);
            let (ns, nn) = (usize::from(next[fs & 63]), usize::from(next[fnn & 63]));
            (fs, fnn) = if pkept { (ns, fnn) } else { (fs, nn) };
            store_regs(&mut self.rings, &u, &v);
            (self.fs, self.fn_) = (fs, fnn);
        }
    };
}
