//! dmt22-core: event-camera processing for recognising assembly primitives.
//!
//! Nothing here knows about Python: functions take borrowed column slices ([`Events`]) and return
//! owned `Vec`s or typed [`Error`]s. The pyo3 crate `dmt22-py` only converts and maps errors.
#![deny(unsafe_code)]

pub mod classes;
pub mod error;
pub mod events;
pub mod features;
pub mod filters;
mod huge_pages;
pub mod io;
pub mod limits;
pub mod metrics;
mod named_enum;
pub mod pipeline;
mod prefetch;
pub mod synth;
pub mod threads;

pub use error::{Error, Result};
pub use events::{Events, OwnedEvents};
