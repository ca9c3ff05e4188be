//! Noise of a DAVIS240C-like sensor, each event labelled with its kind.
//!
//! - leak: every pixel fires at its own Poisson rate, log-normally spread around `leak_hz`,
//!   mostly ON (`leak_on_fraction`);
//! - shot: isolated events at uniformly random pixels, `shot_hz` in total;
//! - hot: `hot_pixels` pixels firing quasi-periodically at `hot_hz_min..hot_hz_max`;
//! - burst: at the start, `burst_events` events at random pixels over `burst_us`, densest first;
//! - flicker: `flicker_hz` times a second a random pixel fires 3-8 events within ~1 ms.

use super::rng::Rng;
use super::{Labelled, Origin, merge};
use crate::error::{Error, Result};

/// Rates of each noise kind. Defaults are calibrated against the EDAT24 idle sample (see the
/// README's table).
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseConfig {
    pub width: u16,
    pub height: u16,
    pub duration_us: i64,
    /// Median per-pixel leak rate (Hz) and the log-normal spread (sigma of ln rate).
    pub leak_hz: f64,
    pub leak_sigma: f64,
    /// Share of leak events that are ON (DAVIS leak events are mostly ON).
    pub leak_on_fraction: f64,
    /// Total shot-noise rate (events/s).
    pub shot_hz: f64,
    pub hot_pixels: usize,
    pub hot_hz_min: f64,
    pub hot_hz_max: f64,
    pub burst_events: u64,
    pub burst_us: i64,
    /// Flicker bursts per second.
    pub flicker_hz: f64,
    pub seed: u64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            width: 240,
            height: 180,
            duration_us: 25_000_000,
            leak_hz: 0.06,
            leak_sigma: 1.7,
            leak_on_fraction: 0.75,
            shot_hz: 1500.0,
            hot_pixels: 6,
            hot_hz_min: 40.0,
            hot_hz_max: 220.0,
            burst_events: 20_000,
            burst_us: 150_000,
            flicker_hz: 150.0,
            seed: 0,
        }
    }
}

/// Bytes one noise event costs at the peak of [`noise`]: its part (x, y, t, p, origin: 14), the
/// merge's sort key (16) and the merged output (14).
const PEAK_EVENT_BYTES: f64 = 44.0;

/// The events `c` makes on average (log-normal leak rates: mean = median * exp(sigma^2 / 2);
/// a hot pixel fires `hz` times a second; a flicker burst has at most 8 events).
fn expected_events(c: &NoiseConfig) -> f64 {
    let secs = c.duration_us as f64 / 1e6;
    let pixels = f64::from(c.width) * f64::from(c.height);
    let leak = pixels * c.leak_hz * (c.leak_sigma * c.leak_sigma / 2.0).exp() * secs;
    let hot = c.hot_pixels as f64 * c.hot_hz_max.max(1e-3) * secs / 0.7;
    leak + c.shot_hz * secs + hot + c.burst_events as f64 + 8.0 * c.flicker_hz * secs
}

/// Fail with [`Error::Limit`] before anything is made when the noise of `c` (a long span, high
/// rates) would pass [`crate::limits::DEFAULT_MAX_BYTES`] at its peak.
fn check_size(c: &NoiseConfig) -> Result<()> {
    let bytes = expected_events(c) * PEAK_EVENT_BYTES;
    // NaN cannot come from finite, non-negative rates; an infinite product saturates
    let bytes = if bytes.is_finite() { bytes as u64 } else { u64::MAX };
    crate::limits::check_bytes(
        || format!("noise events (about {:.0} events over {} us)", expected_events(c), c.duration_us),
        bytes,
        crate::limits::DEFAULT_MAX_BYTES,
        "inject noise into shorter pieces of the recording, or lower the rates",
    )
}

/// Make the noise events of one recording, in time order. Deterministic for a seed. Fails with
/// [`Error::Limit`] before making anything when they would pass
/// [`crate::limits::DEFAULT_MAX_BYTES`] (44 bytes per event at the peak).
pub fn noise(c: &NoiseConfig) -> Result<Labelled> {
    crate::limits::check_sensor(u64::from(c.width), u64::from(c.height), "")?;
    let finite =
        [c.leak_hz, c.leak_sigma, c.leak_on_fraction, c.shot_hz, c.hot_hz_min, c.hot_hz_max, c.flicker_hz];
    if finite.iter().any(|v| !v.is_finite() || *v < 0.0)
        || c.hot_hz_max < c.hot_hz_min
        || c.leak_on_fraction > 1.0
        || c.duration_us < 0
        || c.burst_us < 0
        || c.width == 0
        || c.height == 0
    {
        return Err(Error::InvalidConfig {
            name: "noise",
            reason: format!(
                "rates must be finite and >= 0 Hz, leak_on_fraction in [0, 1], hot_hz_min <= hot_hz_max, \
                 durations >= 0 us; got leak_hz {}, leak_sigma {}, leak_on_fraction {}, shot_hz {}, \
                 hot_hz_min {}, hot_hz_max {}, flicker_hz {}, duration_us {}, burst_us {}",
                c.leak_hz,
                c.leak_sigma,
                c.leak_on_fraction,
                c.shot_hz,
                c.hot_hz_min,
                c.hot_hz_max,
                c.flicker_hz,
                c.duration_us,
                c.burst_us
            ),
        });
    }
    check_size(c)?;
    let mut rng = Rng::new(c.seed);
    let (w, h) = (u64::from(c.width), u64::from(c.height));
    let dur = c.duration_us as f64;
    let secs = dur / 1e6;
    let mut parts = Vec::new();

    let mut leak = Labelled::default();
    for y in 0..c.height {
        for x in 0..c.width {
            let rate = c.leak_hz * (c.leak_sigma * rng.normal()).exp();
            for _ in 0..rng.poisson(rate * secs) {
                let t = (rng.uniform() * dur) as i64;
                leak.push(x, y, t, rng.uniform() < c.leak_on_fraction, Origin::Leak);
            }
        }
    }
    parts.push(leak);

    let mut shot = Labelled::default();
    for _ in 0..rng.poisson(c.shot_hz * secs) {
        let t = (rng.uniform() * dur) as i64;
        shot.push(rng.below(w) as u16, rng.below(h) as u16, t, rng.below(2) == 1, Origin::Shot);
    }
    parts.push(shot);

    let mut hot = Labelled::default();
    for _ in 0..c.hot_pixels {
        let (x, y) = (rng.below(w) as u16, rng.below(h) as u16);
        let hz = c.hot_hz_min + (c.hot_hz_max - c.hot_hz_min) * rng.uniform();
        let on = rng.below(2) == 1;
        let period = 1e6 / hz.max(1e-3);
        let mut t = rng.uniform() * period;
        while t < dur {
            hot.push(x, y, t as i64, on, Origin::Hot);
            t += period * (0.7 + 0.6 * rng.uniform());
        }
    }
    parts.push(hot);

    let mut burst = Labelled::default();
    let burst_us = c.burst_us.min(c.duration_us) as f64;
    for _ in 0..c.burst_events {
        // densest at the start: t = burst_us * u^2
        let u = rng.uniform();
        burst.push(
            rng.below(w) as u16,
            rng.below(h) as u16,
            (burst_us * u * u) as i64,
            rng.below(2) == 1,
            Origin::Burst,
        );
    }
    parts.push(burst);

    let mut flicker = Labelled::default();
    for _ in 0..rng.poisson(c.flicker_hz * secs) {
        let (x, y) = (rng.below(w) as u16, rng.below(h) as u16);
        let mut t = rng.uniform() * dur;
        let on = rng.below(2) == 1;
        for _ in 0..3 + rng.below(6) {
            if t >= dur {
                break;
            }
            flicker.push(x, y, t as i64, on, Origin::Flicker);
            t += 20.0 + rng.exponential(150.0);
        }
    }
    parts.push(flicker);

    Ok(merge(parts))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_match_the_config_and_are_deterministic() {
        let c = NoiseConfig { duration_us: 4_000_000, seed: 3, ..Default::default() };
        let n = noise(&c).unwrap();
        assert_eq!(noise(&c).unwrap(), n);
        let count = |o: Origin| n.origin.iter().filter(|&&k| k == o as u8).count() as f64;
        // log-normal mean = median * exp(sigma^2 / 2)
        let leak_expected = 0.06 * (1.7f64 * 1.7 / 2.0).exp() * 240.0 * 180.0 * 4.0;
        assert!((count(Origin::Leak) / leak_expected - 1.0).abs() < 0.1, "{}", count(Origin::Leak));
        assert!((count(Origin::Shot) / 6000.0 - 1.0).abs() < 0.1);
        assert_eq!(count(Origin::Burst), 20_000.0);
        assert!(n.events.t.windows(2).all(|w| w[0] <= w[1]));
        assert!(n.events.t.iter().all(|&t| (0..4_000_000).contains(&t)));
        assert!(noise(&NoiseConfig { shot_hz: -1.0, ..Default::default() }).is_err());
    }

    /// An 11-day span at the default rates is ~3.7 G events: refused before any is made.
    #[test]
    fn a_long_span_is_refused_before_making_anything() {
        let c = NoiseConfig { duration_us: 11 * 86_400 * 1_000_000, ..Default::default() };
        let e = noise(&c).unwrap_err();
        assert!(matches!(e, Error::Limit { limit: crate::limits::DEFAULT_MAX_BYTES, .. }), "{e}");
        assert!(e.to_string().contains("shorter pieces"), "{e}");
        let hot = NoiseConfig { hot_hz_min: 1e12, hot_hz_max: 1e12, ..Default::default() };
        assert!(matches!(noise(&hot), Err(Error::Limit { .. })));
        // the default 25 s are far below the bound
        assert!(expected_events(&NoiseConfig::default()) * PEAK_EVENT_BYTES < 1e8);
    }
}
