//! The text forms users type: numbers, `NAME=VALUE` settings, states
//! `X1,X2,X3` and axes `NAME=START:END:COUNT`. Errors are typed and name the
//! bad text, never a flag: the command line adds which flag it came from.

use crate::core::model::{ModelError, Params};

/// Text that is not of the expected form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    /// Not a number at all.
    #[error("'{0}' is not a number")]
    NotANumber(String),
    /// NaN or infinite.
    #[error("'{0}' is not a finite number")]
    NotFinite(String),
    /// Not of the named form.
    #[error("'{text}' must look like {form}")]
    Form { text: String, form: &'static str },
    /// A figure width that cannot be laid out, or is too wide.
    #[error("'{text}' is not a width a figure can be drawn at: from {lo_in:.2}in ({lo}px), the narrowest whose map and colour bar fit beside its type, to {hi_in}in ({hi}px)")]
    Width {
        text: String,
        lo_in: f64,
        lo: u32,
        hi_in: f64,
        hi: u32,
    },
    /// A count that is not a whole number.
    #[error("count '{0}' is not a whole number")]
    NotACount(String),
    /// A count of zero.
    #[error("{0}: count must be at least 1, got 0")]
    ZeroCount(String),
    /// An axis name that is neither a parameter nor an initial state.
    #[error("unknown axis '{0}' (expected a parameter, {names}, or an initial state, x1_0, x2_0, x3_0)", names = crate::core::model::PARAM_NAMES.join(", "))]
    UnknownAxis(String),
    /// A name or value the model rejects.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// A number as a user reads it: as typed where that is short, else in
/// scientific notation (1.7e308, not 309 digits).
pub(crate) fn short(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 16 || !v.is_finite() {
        plain
    } else {
        format!("{v:e}")
    }
}

/// A finite number.
pub fn number(text: &str) -> Result<f64, ParseError> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| ParseError::NotANumber(text.trim().to_string()))?;
    if !v.is_finite() {
        return Err(ParseError::NotFinite(text.trim().to_string()));
    }
    Ok(v)
}

/// `NAME=VALUE`, with a parameter name and a finite value.
pub fn assignment(s: &str) -> Result<(String, f64), ParseError> {
    let (name, value) = any_assignment(s)?;
    Params::index_of(&name)?;
    Ok((name, value))
}

/// `NAME=VALUE` with any name (a model file's parameters, checked by the
/// model).
pub fn any_assignment(s: &str) -> Result<(String, f64), ParseError> {
    let Some((name, value)) = s.split_once('=') else {
        return Err(ParseError::Form {
            text: s.to_string(),
            form: "NAME=VALUE",
        });
    };
    let name = name.trim().to_string();
    Ok((name, number(value)?))
}

/// A state `X1,X2,X3`.
pub fn state(text: &str) -> Result<[f64; 3], ParseError> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != 3 {
        return Err(ParseError::Form {
            text: text.to_string(),
            form: "three numbers X1,X2,X3",
        });
    }
    let mut x = [0.0; 3];
    for (x, p) in x.iter_mut().zip(parts) {
        *x = number(p)?;
    }
    Ok(x)
}

/// A count of at least 1, for the axis `name`.
pub fn count(text: &str, name: &str) -> Result<usize, ParseError> {
    let n: usize = text
        .trim()
        .parse()
        .map_err(|_| ParseError::NotACount(text.trim().to_string()))?;
    if n == 0 {
        return Err(ParseError::ZeroCount(name.to_string()));
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forms_and_their_errors() {
        assert_eq!(number(" 2.5 "), Ok(2.5));
        assert_eq!(number("abc"), Err(ParseError::NotANumber("abc".into())));
        assert_eq!(number("inf"), Err(ParseError::NotFinite("inf".into())));
        assert_eq!(assignment("fs=1.5"), Ok(("fs".into(), 1.5)));
        assert!(matches!(assignment("zeta=1"), Err(ParseError::Model(_))));
        assert_eq!(state("-1,0,2"), Ok([-1.0, 0.0, 2.0]));
        assert!(matches!(state("1,2"), Err(ParseError::Form { .. })));
        assert_eq!(count("0", "fs"), Err(ParseError::ZeroCount("fs".into())));
    }
}
