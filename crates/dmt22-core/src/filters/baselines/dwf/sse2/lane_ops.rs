//! The register helpers of the fast DWF kernel whose code is the same at both register widths
//! but for the intrinsics' names: `lane_ops!` writes `far_lanes`, `splat` and `blend` at module
//! level for a module that defines `Reg`, `L`, `REGS` and `pair_bits` (the width's movemask of
//! two registers) and imports its width's intrinsics under the names `set1_epi16`,
//! `add_epi16`, `max_epi16`, `cmpgt_epi16`, `and_si` and `xor_si`, as `ring_loops!` writes the
//! loops (`sse2.rs` for 128-bit registers, `sse2/avx2.rs` for 256-bit ones). The names resolve
//! where the macro is expanded.

/// `lane_ops!("target feature")`: the helpers, compiled for that feature.
macro_rules! lane_ops {
    ($feature:literal) => {
        /// Bit `l` set where lane `l` of the first `V` registers does not support the event with
        /// biased offsets `ku`, `kv` (`max(u + ku, v + kv) > cb - 1`); no bits past `V * L`.
        #[inline]
        #[target_feature(enable = $feature)]
        fn far_lanes<const V: usize>(u: &[Reg; REGS], v: &[Reg; REGS], ku: Reg, kv: Reg, cbm1: Reg) -> u64 {
            let far: [Reg; V] = std::array::from_fn(|c| {
                cmpgt_epi16(max_epi16(add_epi16(u[c], ku), add_epi16(v[c], kv)), cbm1)
            });
            let mut bits = 0u64;
            let mut c = 0;
            while c < V {
                let hi = if c + 1 < V { far[c + 1] } else { far[c] };
                bits |= pair_bits(far[c], hi) << (L * c);
                c += 2;
            }
            bits & (u64::MAX >> (64 - V * L))
        }

        /// `a` in every lane.
        #[inline]
        #[target_feature(enable = $feature)]
        fn splat(a: i16) -> Reg {
            set1_epi16(a)
        }

        /// Write `(a, b)` (broadcast) into the lanes of `u`, `v` where `m` is -1.
        #[inline]
        #[target_feature(enable = $feature)]
        fn blend(u: &mut Reg, v: &mut Reg, a: Reg, b: Reg, m: Reg) {
            *u = xor_si(*u, and_si(xor_si(*u, a), m));
            *v = xor_si(*v, and_si(xor_si(*v, b), m));
        }
    };
}
