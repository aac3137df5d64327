//! Positions in source text and the caret excerpts that point at them.
//!
//! Every error a maintainer or a model sees names a place: `file:line:col`,
//! followed by the offending line and a caret under the column.

use std::borrow::Cow;
use std::fmt;

/// `name` safe to print on a terminal: control characters (escape sequences,
/// newlines), bidirectional overrides and other invisible formatting characters are
/// written as `\u{..}` escapes; anything else is unchanged.
pub fn escaped(name: &str) -> Cow<'_, str> {
    let unsafe_char = |c: char| {
        c.is_control()
            || matches!(c, '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}' | '\u{2060}'..='\u{2069}' | '\u{061C}' | '\u{FEFF}')
    };
    if !name.chars().any(unsafe_char) {
        return Cow::Borrowed(name);
    }
    Cow::Owned(
        name.chars()
            .map(|c| {
                if unsafe_char(c) {
                    format!("\\u{{{:x}}}", c as u32)
                } else {
                    c.to_string()
                }
            })
            .collect(),
    )
}

/// A 1-based line and column in a source text. Column 0 means "the whole line".
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct LineCol {
    /// 1-based line number; 0 when unknown.
    pub line: u32,
    /// 1-based column; 0 when unknown.
    pub col: u32,
}

impl LineCol {
    /// A position at `line`, `col` (both 1-based).
    pub const fn new(line: u32, col: u32) -> Self {
        Self { line, col }
    }

    /// The line and column of byte offset `offset` in `text`.
    pub fn of_offset(text: &str, offset: usize) -> Self {
        let offset = offset.min(text.len());
        let before = &text.as_bytes()[..offset];
        let line = before.iter().filter(|&&b| b == b'\n').count() as u32 + 1;
        let line_start = before
            .iter()
            .rposition(|&b| b == b'\n')
            .map_or(0, |i| i + 1);
        let col = text[line_start..offset].chars().count() as u32 + 1;
        Self { line, col }
    }

    /// Whether the position is known.
    pub const fn is_known(&self) -> bool {
        self.line > 0
    }
}

impl fmt::Display for LineCol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.col) {
            (0, _) => f.write_str("?"),
            (l, 0) => write!(f, "{l}"),
            (l, c) => write!(f, "{l}:{c}"),
        }
    }
}

/// Renders the line of `text` at `pos` with a caret under its column:
///
/// ```text
///    3 |     let x = obs.speed +;
///      |                        ^
/// ```
///
/// Returns an empty string when the position is unknown or past the end.
pub fn caret_excerpt(text: &str, pos: LineCol) -> String {
    if !pos.is_known() {
        return String::new();
    }
    let Some(line) = text.lines().nth(pos.line as usize - 1) else {
        return String::new();
    };
    // Keep excerpts readable even for pathological one-line sources.
    let shown: String = line.chars().take(160).collect();
    let gutter = format!("{:>4} | ", pos.line);
    let mut out = format!("{gutter}{shown}\n");
    if pos.col > 0 {
        let pad: String = shown
            .chars()
            .take(pos.col as usize - 1)
            .map(|c| if c == '\t' { '\t' } else { ' ' })
            .collect();
        out.push_str(&format!("{:>4} | {pad}^\n", ""));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_lines_and_columns() {
        let text = "ab\ncdé\nf";
        assert_eq!(LineCol::of_offset(text, 0), LineCol::new(1, 1));
        assert_eq!(LineCol::of_offset(text, 3), LineCol::new(2, 1));
        assert_eq!(LineCol::of_offset(text, 7), LineCol::new(2, 4));
        assert_eq!(LineCol::of_offset(text, 8), LineCol::new(3, 1));
    }

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(escaped("speed"), "speed");
        assert_eq!(escaped("a\u{1b}[31mred"), "a\\u{1b}[31mred");
        assert_eq!(escaped("x\ny\u{202e}z"), "x\\u{a}y\\u{202e}z");
        assert_eq!(escaped("é ∑"), "é ∑");
    }

    #[test]
    fn excerpt_points_at_the_column() {
        let excerpt = caret_excerpt("let a = 1;\nlet b = ;\n", LineCol::new(2, 9));
        assert_eq!(excerpt, "   2 | let b = ;\n     |         ^\n");
        assert_eq!(caret_excerpt("x", LineCol::new(5, 1)), "");
    }
}
