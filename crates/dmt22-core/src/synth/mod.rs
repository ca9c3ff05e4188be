//! The synthetic DMT22-like corpus (docs/design.md, The synthetic corpus): events from a rendered scene and from
//! noise, each event with its ground-truth origin.
//!
//! The choreography (where the hand, forearm and object are at each step) is small data made
//! by the caller; this module does the per-pixel work: [`render`] turns the scene into signal
//! events by per-pixel log-intensity thresholds, [`noise`] makes the noise of a DAVIS240C, and
//! [`merge`] puts them in time order with their origins.

pub mod noise;
pub mod render;
pub(crate) mod rng;

pub use noise::{NoiseConfig, noise};
pub use render::{RenderConfig, SHAPE_PARAMS, render};

use crate::events::OwnedEvents;
use crate::named_enum::named_enum;

named_enum! {
    /// Where an event comes from; its code (discriminant) is the per-event origin column, and
    /// `ORIGIN_NAMES` holds the names indexed by code.
    pub enum Origin, all ORIGINS, names ORIGIN_NAMES {
        /// The moving hand, forearm or object.
        Signal => "signal",
        /// Background activity (leak events), per-pixel Poisson.
        Leak => "leak",
        /// Shot noise: isolated events anywhere.
        Shot => "shot",
        /// Hot pixels firing at tens to hundreds of Hz.
        Hot => "hot",
        /// The burst of noise at the start of a recording.
        Burst => "burst",
        /// Short same-pixel bursts.
        Flicker => "flicker",
    }
}

/// Events with one origin per event.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Labelled {
    pub events: OwnedEvents,
    pub origin: Vec<u8>,
}

impl Labelled {
    pub(crate) fn push(&mut self, x: u16, y: u16, t: i64, p: bool, origin: Origin) {
        self.events.push(x, y, t, p);
        self.origin.push(origin as u8);
    }
}

/// Merge streams into one in time order (stable: equal times keep the order of `parts`).
pub fn merge(parts: Vec<Labelled>) -> Labelled {
    let n: usize = parts.iter().map(|p| p.origin.len()).sum();
    let mut keys: Vec<(i64, u32, u32)> = Vec::with_capacity(n);
    for (k, part) in parts.iter().enumerate() {
        keys.extend(part.events.t.iter().enumerate().map(|(i, &t)| (t, k as u32, i as u32)));
    }
    keys.sort_unstable();
    let mut out = Labelled { events: OwnedEvents::with_capacity(n), origin: Vec::with_capacity(n) };
    for (t, k, i) in keys {
        let (part, i) = (&parts[k as usize], i as usize);
        out.events.push(part.events.x[i], part.events.y[i], t, part.events.p[i]);
        out.origin.push(part.origin[i]);
    }
    out
}
