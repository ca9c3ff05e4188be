//! Event files: readers and writers that stream in bounded memory, and atomic output.
//!
//! Every error names the file and, for bad content, the byte offset. Writers write to a
//! temporary name beside the target and rename it, so an interrupted write leaves no
//! half-written file under the final name.

pub mod aedat2;
mod atomic;
