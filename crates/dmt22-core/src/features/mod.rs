//! The classifiers' inputs (SPEC section 4): TBR frames and hand-ROI features, as streaming
//! accumulators over event slices. Batch results are the accumulator fed everything at once,
//! so any chunking gives the same result.

pub mod roi;
pub mod tbr;

pub use roi::{RoiAccumulator, RoiConfig, RoiStep};
pub use tbr::{TbrAccumulator, TbrConfig};
