//! The two folds that validation spends its time in, the largest coordinate of a block and the
//! sign flags of a block's time steps, compiled twice: for baseline x86-64 (SSE2, what the
//! wheel targets) and again with AVX2, run where the CPU has it (checked at run time; the
//! check is cached by the standard library). SSE2 has no unsigned 16-bit max and works on two
//! `i64` at a time; AVX2 has both and works on four. The two builds are the same Rust code, so
//! they give the same answer.
//!
//! `unsafe` is allowed in this module alone in `events`: calling a function compiled for AVX2
//! needs it, and each call stands behind the run-time check (see the SAFETY comments).
#![allow(unsafe_code)]

/// The largest value of `v` (0 for an empty slice).
#[inline(always)]
fn max_of(v: &[u16]) -> u16 {
    v.iter().fold(0u16, |m, &v| m.max(v))
}

/// Negative if some `next[i] < prev[i]`, or if some step's sign bits hide it: for each pair,
/// `next - prev` is negative when next < prev unless the subtraction wraps, which can only hide
/// a decrease when next < 0 <= prev, flagged by `next & !prev`. A negative result sends the
/// caller to an exact search (a wrapped increase then finds nothing).
#[inline(always)]
fn step_flags_of(prev: &[i64], next: &[i64]) -> i64 {
    prev.iter().zip(next).fold(0i64, |acc, (&p, &n)| acc | n.wrapping_sub(p) | (n & !p))
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    #[target_feature(enable = "avx2")]
    pub(super) fn max_of(v: &[u16]) -> u16 {
        super::max_of(v)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn step_flags_of(prev: &[i64], next: &[i64]) -> i64 {
        super::step_flags_of(prev, next)
    }

    /// The CPU has AVX2 (cached by the standard library after the first call).
    pub(super) fn detected() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }
}

/// The largest value of `v` (0 for an empty slice).
pub(super) fn largest(v: &[u16]) -> u16 {
    #[cfg(target_arch = "x86_64")]
    if avx2::detected() {
        // SAFETY: the CPU has AVX2, the one feature `avx2::max_of` is compiled for.
        return unsafe { avx2::max_of(v) };
    }
    max_of(v)
}

/// See [`step_flags_of`]: negative where `next` may fall below `prev`.
pub(super) fn step_flags(prev: &[i64], next: &[i64]) -> i64 {
    #[cfg(target_arch = "x86_64")]
    if avx2::detected() {
        // SAFETY: the CPU has AVX2, the one feature `avx2::step_flags_of` is compiled for.
        return unsafe { avx2::step_flags_of(prev, next) };
    }
    step_flags_of(prev, next)
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    proptest! {
        /// Both builds give the same answers (the dispatched one is the AVX2 build where the
        /// CPU has AVX2, so this compares the two there and is trivially true elsewhere).
        #[test]
        fn dispatched_folds_equal_the_baseline_ones(
            v in proptest::collection::vec(any::<u16>(), 0..300),
            t in proptest::collection::vec(any::<i64>(), 1..300),
        ) {
            prop_assert_eq!(super::largest(&v), super::max_of(&v));
            let (prev, next) = (&t[..t.len() - 1], &t[1..]);
            prop_assert_eq!(super::step_flags(prev, next), super::step_flags_of(prev, next));
        }
    }
}
