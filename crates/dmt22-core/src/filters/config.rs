//! Filter configuration: which filters run, their time constants, the subsampling, the packets
//! of the statistics. Defaults are the paper's (s = 4, dt_ba = 1.5 ms, dt_refr = 10 us).

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::named_enum::named_enum;

named_enum! {
    /// The filters, in the order of the table in docs/design.md, Filters; "first remover" statistics use it.
    pub enum Filter, all FILTERS, names FILTER_NAMES {
        FirstEvent => "first_event",
        BackgroundActivity => "background_activity",
        HotPixel => "hot_pixel",
        Refractory => "refractory",
        Polarity => "polarity",
    }
}

impl Filter {
    /// The bit of this filter in a removal pattern.
    pub(crate) fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

/// How the Hot Pixel filter compares an event with the last event of its cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HotPixelRule {
    /// Remove when the last event of the cell was at the same pixel (the paper's stated intent).
    #[default]
    SamePixel,
    /// The paper's equation as printed: pass only if `C0 != x AND C1 != y`, i.e. remove when the
    /// last event of the cell shares the row or the column.
    PaperLiteral,
}

impl HotPixelRule {
    /// The name used in configuration: `"same-pixel"` or `"paper-literal"`.
    pub fn name(self) -> &'static str {
        match self {
            HotPixelRule::SamePixel => "same-pixel",
            HotPixelRule::PaperLiteral => "paper-literal",
        }
    }
}

impl fmt::Display for HotPixelRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for HotPixelRule {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "same-pixel" => Ok(HotPixelRule::SamePixel),
            "paper-literal" => Ok(HotPixelRule::PaperLiteral),
            other => Err(Error::InvalidConfig {
                name: "hot_pixel_rule",
                reason: format!("expected \"same-pixel\" or \"paper-literal\", got {other:?}"),
            }),
        }
    }
}

/// The largest subsampling accepted (cells of 1024 x 1024 pixels cover any sensor).
pub const MAX_SUBSAMPLE: u32 = 1024;

/// Configuration of a filter chain. Times are microseconds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FilterConfig {
    /// Cell side `s` in pixels; a power of two, 1..=1024. Cell of (x, y) is (x >> n, y >> n).
    pub subsample: u32,
    /// Background Activity support time (us): removed when `t - S >= dt_ba_us`.
    pub dt_ba_us: i64,
    /// Refractory period (us): removed when `t - S <= dt_refr_us`.
    pub dt_refr_us: i64,
    /// Polarity support time (us) for the optional polarity filter.
    pub dt_pol_us: i64,
    pub first_event: bool,
    pub background_activity: bool,
    pub hot_pixel: bool,
    pub refractory: bool,
    pub polarity: bool,
    pub hot_pixel_rule: HotPixelRule,
    /// Length of a statistics packet (us); `None` makes each call one packet.
    pub step_us: Option<i64>,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl FilterConfig {
    /// The paper's chain (the only place its defaults are written; the bindings export them).
    pub const DEFAULT: FilterConfig = FilterConfig {
        subsample: 4,
        dt_ba_us: 1500,
        dt_refr_us: 10,
        dt_pol_us: 5000,
        first_event: true,
        background_activity: true,
        hot_pixel: true,
        refractory: true,
        polarity: false,
        hot_pixel_rule: HotPixelRule::SamePixel,
        step_us: Some(30_000),
    };

    /// Check every value; the error names the first one out of range.
    pub fn validate(&self) -> Result<()> {
        if !self.subsample.is_power_of_two() || self.subsample > MAX_SUBSAMPLE {
            return Err(Error::InvalidConfig {
                name: "subsample",
                reason: format!(
                    "must be a power of two from 1 to {MAX_SUBSAMPLE} (1, 2, 4, 8, ...), got {}",
                    self.subsample
                ),
            });
        }
        for (name, value) in
            [("dt_ba_us", self.dt_ba_us), ("dt_refr_us", self.dt_refr_us), ("dt_pol_us", self.dt_pol_us)]
        {
            if value < 0 {
                return Err(Error::InvalidConfig { name, reason: format!("must be >= 0 us, got {value}") });
            }
        }
        if let Some(us) = self.step_us
            && us <= 0
        {
            return Err(Error::InvalidConfig {
                name: "step_us",
                reason: format!("must be > 0 us, got {us}"),
            });
        }
        Ok(())
    }

    /// `n` with `subsample = 2^n`.
    pub fn shift(&self) -> u32 {
        self.subsample.trailing_zeros()
    }

    /// Whether `filter` is switched on.
    pub fn is_enabled(&self, filter: Filter) -> bool {
        match filter {
            Filter::FirstEvent => self.first_event,
            Filter::BackgroundActivity => self.background_activity,
            Filter::HotPixel => self.hot_pixel,
            Filter::Refractory => self.refractory,
            Filter::Polarity => self.polarity,
        }
    }

    /// The bits of the enabled filters.
    pub(crate) fn enabled_bits(&self) -> u8 {
        FILTERS.iter().filter(|f| self.is_enabled(**f)).fold(0, |b, f| b | f.bit())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_papers() {
        let c = FilterConfig::default();
        c.validate().unwrap();
        assert_eq!((c.subsample, c.shift(), c.dt_ba_us, c.dt_refr_us), (4, 2, 1500, 10));
        assert_eq!(c.enabled_bits(), 0b01111);
    }

    #[test]
    fn rejects_bad_values_by_name() {
        let bad = |c: FilterConfig| c.validate().unwrap_err().to_string();
        assert!(bad(FilterConfig { subsample: 3, ..Default::default() }).contains("subsample"));
        assert!(bad(FilterConfig { subsample: 0, ..Default::default() }).contains("subsample"));
        assert!(bad(FilterConfig { dt_ba_us: -1, ..Default::default() }).contains("dt_ba_us"));
        assert!(bad(FilterConfig { step_us: Some(0), ..Default::default() }).contains("step_us"));
        assert!("sideways".parse::<HotPixelRule>().unwrap_err().to_string().contains("sideways"));
        assert_eq!("paper-literal".parse::<HotPixelRule>(), Ok(HotPixelRule::PaperLiteral));
    }
}
