//! The primitive manufacturing tasks the classifiers tell apart (the DMT22 labels), in the
//! order of their class indices. The bindings export them as `dmt22._core.CLASSES`.

/// Class names, indexed by class index (the five primitives of DMT22).
pub const CLASSES: [&str; 5] = ["PickUp", "Place", "Screw", "Hold", "Idle"];
