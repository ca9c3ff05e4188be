//! `named_enum!`: a fieldless enum whose variants each have a fixed snake_case name, declared
//! once with the list of all its variants and the list of their names, so the three never drift
//! apart (the filters of [`crate::filters::Filter`], the origins of [`crate::synth::Origin`]).

/// Declare `pub enum $name` (`repr(u8)`, discriminants 0, 1, ... in the order written), the
/// const `$all` (every variant in that order), the const `$names` (their names, indexed by
/// discriminant) and `$name::name`.
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident, all $all:ident, names $names:ident {
            $($(#[$vmeta:meta])* $variant:ident => $text:literal,)+
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        #[doc = concat!("Every [`", stringify!($name), "`], in discriminant order.")]
        pub const $all: [$name; [$($text),+].len()] = [$($name::$variant),+];

        #[doc = concat!("The name of every [`", stringify!($name), "`], indexed by discriminant.")]
        pub const $names: [&str; [$($text),+].len()] = [$($text),+];

        impl $name {
            /// The snake_case name used across Rust, the bindings and Python.
            pub fn name(self) -> &'static str {
                $names[self as usize]
            }
        }
    };
}

pub(crate) use named_enum;
