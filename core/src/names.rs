//! The one definition of each option's value names: [`option_names!`] gives an enum its `ALL`
//! values, `name()`, `Display`, `FromStr` (the library's [`crate::Error::InvalidParameter`] for a
//! name it does not know) and, behind the `clap` feature, clap's `ValueEnum`, so the CLI's
//! options, the Python package's strings and the JSON spell a value the same way, from here.

/// Names for the values of an option's enum; see the [module](self). The first argument is the
/// enum, the second the parameter's name in errors, then each variant with its name.
#[macro_export]
macro_rules! option_names {
    ($ty:ident, $param:literal, { $first:ident => $first_name:literal $(, $variant:ident => $name:literal)* $(,)? }) => {
        impl $ty {
            /// Every value, in the order the CLI's help lists them.
            pub const ALL: &'static [$ty] = &[$ty::$first $(, $ty::$variant)*];

            /// The value's name on the command line, in the Python package and in JSON.
            pub fn name(self) -> &'static str {
                match self {
                    $ty::$first => $first_name,
                    $($ty::$variant => $name,)*
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = $crate::Error;
            /// A value's name, in any case, white space around it ignored.
            fn from_str(s: &str) -> ::std::result::Result<Self, $crate::Error> {
                let t = s.trim();
                $ty::ALL.iter().copied().find(|v| v.name().eq_ignore_ascii_case(t)).ok_or_else(|| $crate::Error::InvalidParameter {
                    name: $param,
                    value: s.to_string(),
                    reason: concat!("must be ", $first_name $(, " | ", $name)*),
                })
            }
        }

        #[cfg(feature = "clap")]
        impl ::clap::ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                $ty::ALL
            }
            fn to_possible_value(&self) -> ::std::option::Option<::clap::builder::PossibleValue> {
                Some(::clap::builder::PossibleValue::new(self.name()))
            }
        }
    };
}

/// `"a", "b" or "c"`: the names of `values`, quoted, for a message.
pub fn quoted_choices<T: std::fmt::Display>(values: &[T]) -> String {
    let q: Vec<String> = values.iter().map(|v| format!("\"{v}\"")).collect();
    match q.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        Some((last, _)) => last.clone(),
        None => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::quoted_choices;
    use crate::export::ExportFormat;
    use crate::model::ModelKind;
    use crate::params::{Framing, Interpolation, VoteWeight};
    use crate::Error;

    #[test]
    fn every_name_parses_back_to_its_value_in_any_case() {
        fn round_trip<T: std::str::FromStr<Err = Error> + std::fmt::Display + PartialEq + std::fmt::Debug + Copy>(all: &[T]) {
            for &v in all {
                assert_eq!(v.to_string().parse::<T>().unwrap(), v);
                assert_eq!(format!(" {} ", v.to_string().to_uppercase()).parse::<T>().unwrap(), v);
            }
        }
        round_trip(ModelKind::ALL);
        round_trip(VoteWeight::ALL);
        round_trip(Framing::ALL);
        round_trip(Interpolation::ALL);
        round_trip(ExportFormat::ALL);
        assert_eq!("opencv-fisheye".parse::<ExportFormat>().unwrap(), ExportFormat::OpencvFisheye);
        // The JSON's spelling is the same (serde's rename).
        assert_eq!(serde_json::to_string(&VoteWeight::DistanceAndAngle).unwrap(), "\"distance-and-angle\"");
        assert_eq!(serde_json::to_string(&ModelKind::Polynomial).unwrap(), "\"polynomial\"");
    }

    #[test]
    fn an_unknown_name_is_an_invalid_parameter_naming_the_values() {
        match "fisheye".parse::<ModelKind>() {
            Err(Error::InvalidParameter { name: "model", value, reason }) => {
                assert_eq!(value, "fisheye");
                assert_eq!(reason, "must be division | polynomial");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(quoted_choices(Framing::ALL), "\"authors\", \"same\", \"fit\" or \"fill\"");
        assert_eq!(quoted_choices(&[ModelKind::Division]), "\"division\"");
    }
}
