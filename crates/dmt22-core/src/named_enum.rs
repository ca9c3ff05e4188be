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

#[cfg(test)]
mod tests {
    use crate::filters::{FILTERS, Filter};
    use crate::synth::{ORIGIN_NAMES, ORIGINS, Origin};

    #[test]
    fn codes_follow_the_order_written_and_names_match() {
        for (i, o) in ORIGINS.iter().enumerate() {
            assert_eq!(*o as usize, i);
            assert_eq!(o.name(), ORIGIN_NAMES[i]);
        }
        assert_eq!(ORIGIN_NAMES, ["signal", "leak", "shot", "hot", "burst", "flicker"]);
        assert_eq!((Origin::Signal as u8, Origin::Flicker as u8), (0, 5));
        let names: Vec<_> = FILTERS.iter().map(|f| f.name()).collect();
        assert_eq!(names, ["first_event", "background_activity", "hot_pixel", "refractory", "polarity"]);
        assert_eq!((Filter::FirstEvent as u8, Filter::Polarity as u8), (0, 4));
    }
}
