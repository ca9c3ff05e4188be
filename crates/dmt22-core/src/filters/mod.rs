//! The paper's event-noise filters (its section 3.1; docs/design.md, Filters) on one shared, bit-shift
//! subsampled state: First Event, Background Activity, Hot Pixel, Refractory and Polarity.
//!
//! Every event updates the state whether it passes or not, so each filter's test depends only on
//! the stream, never on the other filters' decisions. That is what makes streaming exact (any
//! split into chunks gives the same result) and lets a stream be cut in time across threads
//! (see [`chain`]).

pub mod baselines;
pub mod chain;
pub mod config;
mod kernel;
pub mod stats;

pub use crate::events::Columns;
pub use chain::{FilterChain, Kept, apply, keep_mask};
pub use config::{FILTERS, Filter, FilterConfig, HotPixelRule};
pub use kernel::{ColumnsOut, KERNEL_ENV, NO_AVX512_ENV, filter_kernel, filter_kernel_note, filter_kernels};
pub use stats::{Counts, FilterStats, PacketStats};
