//! The one error type of the core. Every message names what is wrong and where.

/// Everything that can go wrong in the core. Bad input is always an `Err`, never a panic.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    /// The four event columns do not have the same length.
    #[error("x, y, t and p differ in length ({x}, {y}, {t}, {p})")]
    LengthMismatch { x: usize, y: usize, t: usize, p: usize },
    /// A coordinate lies outside the sensor.
    #[error("{column}[{index}] = {value} is outside the sensor ({column} must be < {limit})")]
    OutOfBounds { column: &'static str, index: usize, value: u16, limit: u16 },
    /// Timestamps decrease inside one call.
    #[error("t decreases at index {index}: t[{index}] = {value} us < t[{prev_index}] = {previous} us", prev_index = .index - 1)]
    Unsorted { index: usize, value: i64, previous: i64 },
    /// An event a file format cannot store as it is (it would read back as another value).
    #[error("{column}[{index}] = {value}: {reason}")]
    NotWritable { column: &'static str, index: usize, value: i64, reason: String },
    /// A streaming call starts earlier than the previous call ended.
    #[error("t[0] = {value} us is earlier than the last event already processed ({previous} us)")]
    UnsortedAcrossCalls { value: i64, previous: i64 },
    /// The sensor size is unusable or differs from what an object was built for.
    #[error("invalid sensor size {width} x {height}: {reason}")]
    InvalidSensor { width: u32, height: u32, reason: &'static str },
    /// A configuration value is out of its range.
    #[error("invalid {name}: {reason}")]
    InvalidConfig { name: &'static str, reason: String },
    /// A file's content is not what its format says, at a byte offset.
    #[error("{path}: at byte {offset}: {reason}")]
    BadFile { path: String, offset: u64, reason: String },
    /// A size from input (a sensor side, a result in bytes) is past a limit of
    /// [`crate::limits`]; `hint` says the way out.
    #[error("{what}: {size} {unit} is over the limit of {limit} {unit}; {hint}")]
    Limit { what: String, size: u64, limit: u64, unit: &'static str, hint: String },
    /// The allocator refused memory for `size` bytes of `what` (instead of aborting).
    #[error(
        "{what}: cannot allocate {size} bytes (out of memory); read the file in chunks (iter_chunks) or free memory"
    )]
    OutOfMemory { what: String, size: u64 },
    /// The operating system refused a file operation.
    #[error("{path}: {message}")]
    Io { path: String, kind: std::io::ErrorKind, message: String },
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), kind: source.kind(), message: source.to_string() }
    }
}

/// `Result` with the core's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
