//! Quantities as written → SI `f64`, with a diagnostic for every mismatch.

use super::codes;
use crate::diagnostic::Diagnostic;
use crate::syntax::ast::{Quantity, Suffix, Unit};

/// The physical dimension a value must have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Newtons.
    Force,
    /// Seconds.
    Time,
    /// Metres per second.
    Speed,
    /// A fraction, written in `%`.
    Ratio,
    /// A multiple of σ, written `2σ`.
    Sigma,
}

impl Dimension {
    /// A phrase for messages: "a length".
    pub fn phrase(self) -> &'static str {
        match self {
            Dimension::Length => "a length",
            Dimension::Angle => "an angle",
            Dimension::Force => "a force",
            Dimension::Time => "a time",
            Dimension::Speed => "a speed",
            Dimension::Ratio => "a percentage",
            Dimension::Sigma => "a multiple of σ",
        }
    }

    /// An example value for help lines.
    pub fn example(self) -> &'static str {
        match self {
            Dimension::Length => "4 mm",
            Dimension::Angle => "1 deg",
            Dimension::Force => "10 N",
            Dimension::Time => "30 s",
            Dimension::Speed => "2 mm/s",
            Dimension::Ratio => "80%",
            Dimension::Sigma => "3σ",
        }
    }
}

/// The dimension of a unit and its factor to SI.
///
/// ```
/// use sigmatask::check::units::{unit_to_si, Dimension};
/// use sigmatask::syntax::ast::Unit;
/// assert_eq!(unit_to_si(Unit::Millimetre), (Dimension::Length, 1e-3));
/// ```
pub fn unit_to_si(unit: Unit) -> (Dimension, f64) {
    match unit {
        Unit::Micrometre => (Dimension::Length, 1e-6),
        Unit::Millimetre => (Dimension::Length, 1e-3),
        Unit::Centimetre => (Dimension::Length, 1e-2),
        Unit::Metre => (Dimension::Length, 1.0),
        Unit::Degree => (Dimension::Angle, std::f64::consts::PI / 180.0),
        Unit::Radian => (Dimension::Angle, 1.0),
        Unit::Newton => (Dimension::Force, 1.0),
        Unit::Millisecond => (Dimension::Time, 1e-3),
        Unit::Second => (Dimension::Time, 1.0),
        Unit::MillimetrePerSecond => (Dimension::Speed, 1e-3),
        Unit::MetrePerSecond => (Dimension::Speed, 1.0),
        Unit::Percent => (Dimension::Ratio, 1e-2),
    }
}

/// `what` names the value in messages ("`force`", "the radius").
/// Returns the value in SI, or the diagnostic that says why not.
pub fn to_si(quantity: &Quantity, dimension: Dimension, what: &str) -> Result<f64, Diagnostic> {
    finite(quantity)?;
    match quantity.suffix {
        Suffix::None => Err(
            Diagnostic::error(codes::missing_unit, format!("{what} needs a unit"))
                .with_label(
                    quantity.span,
                    format!("expected {} here", dimension.phrase()),
                )
                .with_help(format!(
                    "write it with its unit, for example `{}`",
                    dimension.example()
                )),
        ),
        Suffix::Sigma if dimension == Dimension::Sigma => Ok(quantity.value),
        Suffix::Sigma => Err(wrong(quantity, dimension, what, "a multiple of σ")),
        Suffix::Unit(unit) => {
            let (found, factor) = unit_to_si(unit);
            if found == dimension {
                Ok(quantity.value * factor)
            } else {
                Err(wrong(quantity, dimension, what, found.phrase()))
            }
        }
    }
}

/// Like [`to_si`], and the value must be greater than zero.
pub fn positive_si(
    quantity: &Quantity,
    dimension: Dimension,
    what: &str,
) -> Result<f64, Diagnostic> {
    let value = to_si(quantity, dimension, what)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(
            Diagnostic::error(codes::non_positive, format!("{what} must be positive"))
                .with_label(quantity.span, "zero or negative")
                .with_help(format!(
                    "use a value above zero, like `{}`",
                    dimension.example()
                )),
        )
    }
}

/// A percentage between 0 and 100 %, as a fraction.
pub fn percent(quantity: &Quantity, what: &str) -> Result<f64, Diagnostic> {
    let fraction = to_si(quantity, Dimension::Ratio, what)?;
    if (0.0..=1.0).contains(&fraction) {
        Ok(fraction)
    } else {
        Err(Diagnostic::error(
            codes::percent_out_of_range,
            format!("{what} must lie between 0% and 100%"),
        )
        .with_label(
            quantity.span,
            format!("{}% is outside 0–100%", quantity.text),
        )
        .with_help("a percentage is a share: from 0% to 100%"))
    }
}

/// A whole number without a unit, within `min..=max`.
pub fn count(quantity: &Quantity, min: u64, max: u64, what: &str) -> Result<usize, Diagnostic> {
    finite(quantity)?;
    if quantity.suffix != Suffix::None {
        return Err(Diagnostic::error(
            codes::wrong_unit,
            format!("{what} is a count and takes no unit"),
        )
        .with_label(quantity.span, "a count has no unit")
        .with_help(format!("write a whole number, for example `{what}={min}`")));
    }
    let whole = !quantity.text.contains(['.', 'e', 'E']) && quantity.value >= 0.0;
    if !whole {
        return Err(Diagnostic::error(
            codes::not_a_count,
            format!("{what} must be a whole number"),
        )
        .with_label(quantity.span, "not a whole number")
        .with_help(format!("write a whole number from {min} to {max}")));
    }
    if quantity.value < min as f64 || quantity.value > max as f64 {
        return Err(Diagnostic::error(
            codes::count_out_of_range,
            format!("{what} must be between {min} and {max}"),
        )
        .with_label(quantity.span, format!("{} is out of range", quantity.text))
        .with_help(format!("choose a value from {min} to {max}")));
    }
    Ok(quantity.value as usize)
}

fn finite(quantity: &Quantity) -> Result<(), Diagnostic> {
    if quantity.value.is_finite() {
        Ok(())
    } else {
        Err(
            Diagnostic::error(codes::number_out_of_range, "number too large")
                .with_label(quantity.span, "does not fit a 64-bit float")
                .with_help("use a smaller unit's multiple, or check the digits"),
        )
    }
}

fn wrong(quantity: &Quantity, dimension: Dimension, what: &str, found: &str) -> Diagnostic {
    Diagnostic::error(
        codes::wrong_unit,
        format!("{what} takes {}, not {found}", dimension.phrase()),
    )
    .with_label(quantity.span, format!("this is {found}"))
    .with_help(format!("for example `{}`", dimension.example()))
}
