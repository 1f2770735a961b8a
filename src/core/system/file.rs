//! The model file: TOML read with every value's place kept, checked name by
//! name and expression by expression, so that each refusal says its line
//! and column. What it declares is described in the book's "Your own
//! system" page.

use super::parse::{self, Ast, ExprError, FUNCTIONS};
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

/// The largest model file read (a model is a page of text; this keeps a
/// mistaken path to a data file from being parsed).
pub const MAX_TEXT: usize = 1 << 20;

/// An error in a model file, at a line and column of it (both from 1).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}:{line}:{column}: {message}")]
pub struct ModelFileError {
    /// The file's name, or `<string>` for text given directly.
    pub origin: String,
    pub line: usize,
    pub column: usize,
    pub message: String,
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Raw {
    pub name: String,
    #[serde(default)]
    pub source: String,
    /// The switching function h(t, x, p).
    pub switching: Spanned<String>,
    pub time: Option<RawTime>,
    #[serde(rename = "state")]
    pub states: Spanned<Vec<RawQuantity>>,
    #[serde(rename = "parameter", default)]
    pub params: Vec<RawQuantity>,
    #[serde(default)]
    pub aux: BTreeMap<Spanned<String>, Spanned<String>>,
    pub field: Spanned<RawField>,
    pub regimes: Option<RawRegimes>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTime {
    /// The forcing period, an expression of the parameters.
    pub period: Option<Spanned<String>>,
    /// For an autonomous system: the Poincaré section's function (crossed
    /// upwards); the switching function when absent.
    pub section: Option<Spanned<String>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawQuantity {
    pub name: Spanned<String>,
    #[serde(default)]
    pub symbol: Option<String>,
    #[serde(default)]
    pub unit: String,
    /// A parameter's default value.
    pub default: Option<Spanned<f64>>,
    /// A state's initial value.
    pub start: Option<Spanned<f64>>,
    /// Bounds a parameter must keep (inclusive).
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// A parameter that must be above its `min`, not equal to it.
    #[serde(default)]
    pub positive: bool,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawField {
    /// f₋, where h < 0.
    pub minus: Option<Spanned<Vec<Spanned<String>>>>,
    /// f₊, where h > 0.
    pub plus: Option<Spanned<Vec<Spanned<String>>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRegimes {
    pub minus: Option<String>,
    pub plus: Option<String>,
    pub sliding: Option<String>,
}

/// Reserved words: WGSL's keywords and reserved words, Rust's keywords,
/// and the language's own names, none of which may name a quantity.
const RESERVED: &[&str] = &[
    // The language.
    "t",
    "pi", // WGSL keywords.
    "alias",
    "break",
    "case",
    "const",
    "const_assert",
    "continue",
    "continuing",
    "default",
    "diagnostic",
    "discard",
    "else",
    "enable",
    "false",
    "fn",
    "for",
    "if",
    "let",
    "loop",
    "override",
    "requires",
    "return",
    "struct",
    "switch",
    "true",
    "var",
    "while", // WGSL types.
    "bool",
    "f16",
    "f32",
    "f64",
    "i32",
    "i64",
    "u32",
    "u64",
    "vec2",
    "vec3",
    "vec4",
    "mat2x2",
    "mat3x3",
    "mat4x4",
    "array",
    "atomic",
    "ptr",
    "sampler",
    "texture_2d", // WGSL reserved words.
    "NULL",
    "Self",
    "abstract",
    "active",
    "alignas",
    "alignof",
    "as",
    "asm",
    "asm_fragment",
    "async",
    "attribute",
    "auto",
    "await",
    "become",
    "cast",
    "catch",
    "class",
    "co_await",
    "co_return",
    "co_yield",
    "coherent",
    "column_major",
    "common",
    "compile",
    "compile_fragment",
    "concept",
    "const_cast",
    "consteval",
    "constexpr",
    "constinit",
    "crate",
    "debugger",
    "decltype",
    "delete",
    "demote",
    "demote_to_helper",
    "do",
    "dynamic_cast",
    "enum",
    "explicit",
    "export",
    "extends",
    "extern",
    "external",
    "fallthrough",
    "filter",
    "final",
    "finally",
    "friend",
    "from",
    "fxgroup",
    "get",
    "goto",
    "groupshared",
    "highp",
    "impl",
    "implements",
    "import",
    "inline",
    "instanceof",
    "interface",
    "layout",
    "lowp",
    "macro",
    "macro_rules",
    "match",
    "mediump",
    "meta",
    "mod",
    "module",
    "move",
    "mut",
    "mutable",
    "namespace",
    "new",
    "nil",
    "noexcept",
    "noinline",
    "nointerpolation",
    "non_coherent",
    "noncoherent",
    "noperspective",
    "null",
    "nullptr",
    "of",
    "operator",
    "package",
    "packoffset",
    "partition",
    "pass",
    "patch",
    "pixelfragment",
    "precise",
    "precision",
    "premerge",
    "priv",
    "protected",
    "pub",
    "public",
    "readonly",
    "ref",
    "regardless",
    "register",
    "reinterpret_cast",
    "require",
    "resource",
    "restrict",
    "self",
    "set",
    "shared",
    "sizeof",
    "smooth",
    "snorm",
    "static",
    "static_assert",
    "static_cast",
    "std",
    "subroutine",
    "super",
    "target",
    "template",
    "this",
    "thread_local",
    "throw",
    "trait",
    "try",
    "type",
    "typedef",
    "typeid",
    "typename",
    "typeof",
    "union",
    "unless",
    "unorm",
    "unsafe",
    "unsized",
    "use",
    "using",
    "varying",
    "virtual",
    "volatile",
    "wgsl",
    "where",
    "with",
    "writeonly",
    "yield", // Rust keywords not above.
    "dyn",
    "in",
    "priv",
    "box",
    "gen",
];

/// Line and column (from 1, in characters) of a byte offset.
pub(super) fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, column)
}

/// Where things are in the file, to turn byte offsets into errors.
pub(super) struct Place<'a> {
    pub origin: &'a str,
    pub text: &'a str,
}

impl Place<'_> {
    pub fn error(&self, offset: usize, message: impl Into<String>) -> ModelFileError {
        let (line, column) = line_column(self.text, offset);
        ModelFileError {
            origin: self.origin.to_string(),
            line,
            column,
            message: message.into(),
        }
    }

    /// The byte offset in the file where a string value's text begins (its
    /// expressions' spans are relative to it); the opening quote when the
    /// written text differs from the value (escapes), so that errors still
    /// land on the right string.
    fn content_start(&self, value: &Spanned<String>) -> usize {
        let span = value.span();
        let written = &self.text[span.clone()];
        let quote = if written.starts_with("\"\"\"") || written.starts_with("'''") {
            3
        } else {
            1
        };
        let mut start = span.start + quote;
        if quote == 3 && self.text[start..].starts_with('\n') {
            start += 1;
        }
        let end = span.end.saturating_sub(quote).max(start);
        if &self.text[start..end] == value.get_ref().as_str() {
            start
        } else {
            span.start
        }
    }

    /// Parses an expression written as a string value.
    pub fn expression(&self, value: &Spanned<String>) -> Result<Written, ModelFileError> {
        let base = self.content_start(value);
        parse::parse(value.get_ref())
            .map(|ast| Written { ast, base })
            .map_err(|e| self.expr_error(base, e))
    }

    pub fn expr_error(&self, base: usize, e: ExprError) -> ModelFileError {
        self.error(base + e.span.start, e.message)
    }
}

/// A parsed expression and where its text begins in the file.
#[derive(Debug, Clone)]
pub(super) struct Written {
    pub ast: Ast,
    pub base: usize,
}

/// Reads the TOML of a model file: the text's size, its encoding, then the
/// document's shape.
pub(super) fn read(origin: &str, bytes: &[u8]) -> Result<(String, Raw), ModelFileError> {
    let whole = ModelFileError {
        origin: origin.to_string(),
        line: 1,
        column: 1,
        message: String::new(),
    };
    if bytes.len() > MAX_TEXT {
        return Err(ModelFileError {
            message: format!(
                "the model file is {} bytes; a model file may be at most {} bytes (is this a model file?)",
                bytes.len(),
                MAX_TEXT
            ),
            ..whole
        });
    }
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t.to_string(),
        Err(e) => {
            let valid = &bytes[..e.valid_up_to()];
            let text = std::str::from_utf8(valid).expect("the prefix is valid");
            let (line, column) = line_column(text, text.len());
            return Err(ModelFileError {
                line,
                column,
                message: format!(
                    "the model file is not UTF-8 text (byte 0x{:02x} at offset {})",
                    bytes[e.valid_up_to()],
                    e.valid_up_to()
                ),
                ..whole
            });
        }
    };
    let place = Place {
        origin,
        text: &text,
    };
    let raw: Raw = toml::from_str(&text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        place.error(offset, e.message().trim_end().replace('\n', " "))
    })?;
    Ok((text, raw))
}

/// Checks a quantity's (or an auxiliary expression's) name.
pub(super) fn check_name(place: &Place, name: &Spanned<String>) -> Result<(), ModelFileError> {
    let n = name.get_ref();
    let ident = n
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    let offset = name.span().start;
    if !ident {
        return Err(place.error(
            offset,
            format!("'{n}' is not a name: use letters, digits and '_', starting with a letter (put other characters in `symbol`)"),
        ));
    }
    if n.starts_with("__") || n.starts_with("m_") {
        return Err(place.error(
            offset,
            format!("'{n}' is reserved: names may not start with '__' or 'm_'"),
        ));
    }
    if RESERVED.contains(&n.as_str()) || FUNCTIONS.iter().any(|(f, _)| f == n) {
        return Err(place.error(
            offset,
            format!("'{n}' is a reserved word (of the model language, WGSL or Rust); choose another name"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_columns_count_characters() {
        let text = "a\nbé c\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 2), (2, 1));
        assert_eq!(line_column(text, 6), (2, 4));
    }
}
