//! Names for closed sets of modes (stereo modes, interpolations, presets …), shared by
//! flags and scripts: one table per enum gives its `NAMES`, `Display` and a `FromStr`
//! whose error lists the known names.

/// Implements `NAMES`, `name()`, `Display` and `FromStr` (case-insensitive; the error
/// names `$what` and lists every name) for a fieldless enum from one table:
/// `names!(Mode, "stereo mode", [Mode::A => "a", Mode::B => "b"]);`
#[macro_export]
macro_rules! names {
    ($ty:ty, $what:literal, [$($variant:path => $name:literal),+ $(,)?]) => {
        impl $ty {
            /// Every name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($name),+];

            /// The name flags and scripts use.
            pub fn name(self) -> &'static str {
                match self {
                    $($variant => $name,)+
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                $(if s.eq_ignore_ascii_case($name) {
                    return Ok($variant);
                })+
                Err(format!(
                    "unknown {} {:?} (known: {})",
                    $what,
                    s,
                    <$ty>::NAMES.join(", ")
                ))
            }
        }
    };
}

#[cfg(test)]
mod tests {
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Fruit {
        Apple,
        Pear,
    }
    names!(Fruit, "fruit", [Fruit::Apple => "apple", Fruit::Pear => "pear"]);

    #[test]
    fn names_round_trip_and_unknown_ones_list_the_known() {
        assert_eq!("PEAR".parse::<Fruit>(), Ok(Fruit::Pear));
        assert_eq!(Fruit::Apple.to_string(), "apple");
        assert_eq!(
            "plum".parse::<Fruit>().unwrap_err(),
            "unknown fruit \"plum\" (known: apple, pear)"
        );
    }
}
