//! Typed reads from a parsed TOML tree that keep going: every missing field, wrong
//! type, value out of range or unknown field becomes a [`ScenarioProblem`] with its
//! line and dotted field path, and the read returns `None`, so one pass reports all.

use super::ScenarioProblem;
use crate::scenario::spec::Span;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A table being read: its entries, its dotted path (`traffic.counts`) and its line.
#[derive(Clone, Copy)]
pub(crate) struct Tbl<'a, 'i> {
    pub table: &'a DeTable<'i>,
    pub path: &'a str,
    pub line: u32,
}

/// The problems found so far in one file.
pub(crate) struct Reader<'t> {
    text: &'t str,
    file: &'t str,
    pub problems: Vec<ScenarioProblem>,
}

impl<'t> Reader<'t> {
    /// A reader of `text`, named `file` in messages.
    pub fn new(text: &'t str, file: &'t str) -> Self {
        Self {
            text,
            file,
            problems: Vec::new(),
        }
    }

    /// The 1-based line of byte `offset`.
    pub fn line(&self, offset: usize) -> u32 {
        line_of(self.text, offset)
    }

    /// Records a problem at `line` in field `field`.
    pub fn problem(&mut self, line: u32, field: impl Into<String>, message: impl Into<String>) {
        self.problems.push(ScenarioProblem {
            file: self.file.to_string(),
            line,
            field: field.into(),
            message: message.into(),
        });
    }

    /// `path.key`, or `key` at the top level.
    pub fn field(t: &Tbl, key: &str) -> String {
        if t.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", t.path)
        }
    }

    /// Reports every key of `t` not in `allowed`, with the nearest allowed one.
    pub fn only(&mut self, t: &Tbl, allowed: &[&str]) {
        for (k, _) in t.table.iter() {
            let key: &str = k.get_ref();
            if allowed.contains(&key) {
                continue;
            }
            let hint = did_you_mean(key, allowed)
                .map(|s| format!("; did you mean `{s}`?"))
                .unwrap_or_else(|| format!("; allowed: {}", allowed.join(", ")));
            let line = self.line(k.span().start);
            self.problem(line, Self::field(t, key), format!("unknown field{hint}"));
        }
    }

    /// The value of `key`, if present.
    pub fn get<'a, 'i>(t: &Tbl<'a, 'i>, key: &str) -> Option<&'a Spanned<DeValue<'i>>> {
        t.table.get(key)
    }

    /// The value of required `key`, or a problem saying it is missing.
    pub fn need<'a, 'i>(&mut self, t: &Tbl<'a, 'i>, key: &str) -> Option<&'a Spanned<DeValue<'i>>> {
        let v = Self::get(t, key);
        if v.is_none() {
            self.problem(t.line, Self::field(t, key), "missing (it is required)");
        }
        v
    }

    /// A number (integer or float) in `[lo, hi]`, from a value at `field`.
    pub fn number_of(
        &mut self,
        v: &Spanned<DeValue>,
        field: &str,
        lo: f64,
        hi: f64,
    ) -> Option<f64> {
        let line = self.line(v.span().start);
        let x = match v.get_ref() {
            DeValue::Float(f) => f.as_str().replace('_', "").parse::<f64>().ok(),
            DeValue::Integer(i) => i64::from_str_radix(&i.as_str().replace('_', ""), i.radix())
                .ok()
                .map(|n| n as f64),
            other => {
                self.problem(
                    line,
                    field,
                    format!("expected a number, found {}", other.type_str()),
                );
                return None;
            }
        };
        let Some(x) = x.filter(|x| x.is_finite()) else {
            self.problem(line, field, "expected a finite number");
            return None;
        };
        if x < lo || x > hi {
            self.problem(line, field, format!("{x} is out of range [{lo}, {hi}]"));
            return None;
        }
        Some(x)
    }

    /// Required number `key` of `t` in `[lo, hi]`.
    pub fn num(&mut self, t: &Tbl, key: &str, lo: f64, hi: f64) -> Option<f64> {
        let v = self.need(t, key)?;
        self.number_of(v, &Self::field(t, key), lo, hi)
    }

    /// Required non-negative integer `key` of `t` in `[lo, hi]`.
    pub fn int(&mut self, t: &Tbl, key: &str, lo: usize, hi: usize) -> Option<usize> {
        let v = self.need(t, key)?;
        self.int_of(v, &Self::field(t, key), lo, hi)
    }

    /// A non-negative integer in `[lo, hi]` from a value at `field`.
    pub fn int_of(
        &mut self,
        v: &Spanned<DeValue>,
        field: &str,
        lo: usize,
        hi: usize,
    ) -> Option<usize> {
        let line = self.line(v.span().start);
        let DeValue::Integer(i) = v.get_ref() else {
            self.problem(
                line,
                field,
                format!("expected an integer, found {}", v.get_ref().type_str()),
            );
            return None;
        };
        match u64::from_str_radix(&i.as_str().replace('_', ""), i.radix()) {
            Ok(n) if (lo as u64..=hi as u64).contains(&n) => Some(n as usize),
            _ => {
                self.problem(line, field, format!("{i} is out of range [{lo}, {hi}]"));
                None
            }
        }
    }

    /// Required boolean `key` of `t`.
    pub fn boolean(&mut self, t: &Tbl, key: &str) -> Option<bool> {
        let v = self.need(t, key)?;
        match v.get_ref() {
            DeValue::Boolean(b) => Some(*b),
            other => {
                let line = self.line(v.span().start);
                let msg = format!("expected true or false, found {}", other.type_str());
                self.problem(line, Self::field(t, key), msg);
                None
            }
        }
    }

    /// A string from a value at `field`, with its line.
    pub fn string_of(&mut self, v: &Spanned<DeValue>, field: &str) -> Option<(String, u32)> {
        let line = self.line(v.span().start);
        match v.get_ref() {
            DeValue::String(s) => Some((s.to_string(), line)),
            other => {
                self.problem(
                    line,
                    field,
                    format!("expected a string, found {}", other.type_str()),
                );
                None
            }
        }
    }

    /// Required string `key` of `t`, with its line.
    pub fn string(&mut self, t: &Tbl, key: &str) -> Option<(String, u32)> {
        let v = self.need(t, key)?;
        self.string_of(v, &Self::field(t, key))
    }

    /// Required string `key` of `t`, one of `allowed`: its index.
    pub fn choice(&mut self, t: &Tbl, key: &str, allowed: &[&str]) -> Option<usize> {
        let (s, line) = self.string(t, key)?;
        self.choice_of(&s, line, &Self::field(t, key), allowed)
    }

    /// `s` (at `line`, field `field`) as an index into `allowed`.
    pub fn choice_of(
        &mut self,
        s: &str,
        line: u32,
        field: &str,
        allowed: &[&str],
    ) -> Option<usize> {
        if let Some(i) = allowed.iter().position(|a| *a == s) {
            return Some(i);
        }
        let hint = did_you_mean(s, allowed)
            .map(|a| format!("did you mean `{a}`? "))
            .unwrap_or_default();
        self.problem(
            line,
            field,
            format!(
                "`{s}` is not allowed; {hint}allowed: {}",
                allowed.join(", ")
            ),
        );
        None
    }

    /// Required `[lo, hi]` pair `key` of `t` with `min ≤ lo < hi ≤ max`.
    pub fn span(&mut self, t: &Tbl, key: &str, min: f64, max: f64) -> Option<Span> {
        let v = self.need(t, key)?;
        self.span_of(v, &Self::field(t, key), min, max)
    }

    /// A `[lo, hi]` pair from a value at `field`.
    pub fn span_of(
        &mut self,
        v: &Spanned<DeValue>,
        field: &str,
        min: f64,
        max: f64,
    ) -> Option<Span> {
        let line = self.line(v.span().start);
        let items = match v.get_ref() {
            DeValue::Array(a) if a.len() == 2 => a,
            _ => {
                self.problem(line, field, "expected [low, high], two numbers");
                return None;
            }
        };
        let lo = self.number_of(&items[0], field, min, max);
        let hi = self.number_of(&items[1], field, min, max);
        let (lo, hi) = (lo?, hi?);
        if lo >= hi {
            self.problem(line, field, format!("low {lo} must be below high {hi}"));
            return None;
        }
        Some((lo, hi))
    }

    /// Sub-table `key` of `t` (a problem if present but not a table, or required and
    /// missing).
    pub fn table<'a, 'i>(
        &mut self,
        t: &Tbl<'a, 'i>,
        key: &str,
        path: &'a str,
        required: bool,
    ) -> Option<Tbl<'a, 'i>> {
        let v = if required {
            self.need(t, key)?
        } else {
            Self::get(t, key)?
        };
        self.table_of(v, path)
    }

    /// A value as a table at `path`.
    pub fn table_of<'a, 'i>(
        &mut self,
        v: &'a Spanned<DeValue<'i>>,
        path: &'a str,
    ) -> Option<Tbl<'a, 'i>> {
        let line = self.line(v.span().start);
        match v.get_ref() {
            DeValue::Table(table) => Some(Tbl { table, path, line }),
            other => {
                self.problem(
                    line,
                    path,
                    format!("expected a table, found {}", other.type_str()),
                );
                None
            }
        }
    }

    /// The array of strings `key` of `t`, each with its line.
    pub fn strings(&mut self, t: &Tbl, key: &str) -> Option<Vec<(String, u32)>> {
        let v = self.need(t, key)?;
        let field = Self::field(t, key);
        let DeValue::Array(a) = v.get_ref() else {
            let line = self.line(v.span().start);
            self.problem(line, field, "expected an array of strings");
            return None;
        };
        let mut out = Vec::new();
        for item in a.iter() {
            out.push(self.string_of(item, &field)?);
        }
        Some(out)
    }
}

/// The 1-based line of byte `offset` of `text`.
pub(crate) fn line_of(text: &str, offset: usize) -> u32 {
    let offset = offset.min(text.len());
    text.as_bytes()[..offset]
        .iter()
        .filter(|&&b| b == b'\n')
        .count() as u32
        + 1
}

/// The allowed word nearest `word` (edit distance at most a third of its length, and
/// at least 1), if one is that near.
pub(crate) fn did_you_mean<'a>(word: &str, allowed: &[&'a str]) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1);
    allowed
        .iter()
        .map(|a| (edit_distance(word, a), *a))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, a)| a)
}

/// Edit distance over characters, a swap of two neighbours counting as one edit
/// (optimal string alignment).
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut best = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                best = best.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = best;
        }
    }
    d[a.len()][b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions_are_near_misses_only() {
        let allowed = ["length_m", "lanes", "speed_limit_mps"];
        assert_eq!(did_you_mean("lenght_m", &allowed), Some("length_m"));
        assert_eq!(did_you_mean("lane", &allowed), Some("lanes"));
        assert_eq!(did_you_mean("hihg", &["low", "high"]), Some("high"));
        assert_eq!(did_you_mean("colour", &allowed), None);
        assert_eq!(line_of("a\nb\nc", 4), 3);
    }
}
