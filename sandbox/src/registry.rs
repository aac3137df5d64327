//! The typed observation registry: every variable a reward may read.
//!
//! `observation_registry.toml` lists variables as `[[variable]]` tables:
//!
//! ```toml
//! [[variable]]
//! name = "ego_speed"
//! type = "float"            # float | int | bool
//! unit = "m/s"
//! range = [0.0, 40.0]       # [min, max]; optional for bool
//! description = "Speed of the ego vehicle."
//! default = 0.0             # optional; used where a value is not given
//! source = "ego_speed"      # a signal of the host's catalogue ...
//!
//! [[variable]]
//! name = "speed_ratio"
//! type = "float"
//! unit = "1"
//! range = [0.0, 2.0]
//! description = "Ego speed over the speed limit."
//! expr = "ego_speed / max(speed_limit, 0.1)"   # ... or a Rhai expression over earlier variables
//! ```
//!
//! Loading never stops at the first problem: [`Registry::parse`] (in `registry_file`)
//! returns every problem it finds (file, line, field), so a maintainer fixes them all
//! in one pass.
//! Variables are addressed by [`VarIndex`] (their position in the file) everywhere
//! on the hot path.

use std::collections::HashMap;
use std::fmt;

/// The type of a registry variable (and of a host signal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VarType {
    /// A 64-bit float.
    Float,
    /// A 64-bit integer (carried as a whole `f64` in frames).
    Int,
    /// A boolean (carried as 0 or 1 in frames).
    Bool,
}

impl VarType {
    /// The name used in the registry file.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Float => "float",
            Self::Int => "int",
            Self::Bool => "bool",
        }
    }

    /// Parses a registry type name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "float" => Some(Self::Float),
            "int" => Some(Self::Int),
            "bool" => Some(Self::Bool),
            _ => None,
        }
    }

    /// Whether `v` is a valid value of this type in a frame.
    pub fn admits(self, v: f64) -> bool {
        match self {
            Self::Float => true,
            Self::Int => v.is_finite() && v.fract() == 0.0,
            Self::Bool => v == 0.0 || v == 1.0,
        }
    }
}

impl fmt::Display for VarType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One named signal the host (the simulator, through the engine) provides each step.
///
/// The host is the source of truth for what a signal means: a registry variable with
/// `source = "<signal>"` takes the signal's description when it gives none, and — for a
/// signal the host describes (a non-empty description) — its type, unit, range and
/// default must agree with what the host says here. A signal known by name, type and
/// unit only ([`SignalInfo::new`]) is not checked beyond its name.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalInfo {
    /// The signal's name, as registry `source` fields refer to it.
    pub name: String,
    /// Its type.
    pub ty: VarType,
    /// Its unit (`""`, `"-"` and `"1"` all mean dimensionless).
    pub unit: String,
    /// What it means (empty when the host does not say).
    pub description: String,
    /// The values it can take, where the host bounds it by construction.
    pub range: Option<(f64, f64)>,
    /// What it reports when there is nothing to measure, where that is a fixed number.
    pub none: Option<f64>,
}

impl SignalInfo {
    /// A signal known by name, type and unit only.
    pub fn new(name: impl Into<String>, ty: VarType, unit: impl Into<String>) -> SignalInfo {
        SignalInfo {
            name: name.into(),
            ty,
            unit: unit.into(),
            description: String::new(),
            range: None,
            none: None,
        }
    }
}

/// The signals a host provides, in the order of the value slices it passes in.
///
/// The sandbox does not know the simulator: the host hands its catalogue over.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SignalCatalogue {
    signals: Vec<SignalInfo>,
    by_name: HashMap<String, usize>,
}

impl SignalCatalogue {
    /// A catalogue of `signals`, in the order the host's value slices use.
    pub fn new(signals: impl IntoIterator<Item = SignalInfo>) -> Self {
        let signals: Vec<SignalInfo> = signals.into_iter().collect();
        let by_name = signals
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        Self { signals, by_name }
    }

    /// The position of the signal called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).copied()
    }

    /// All signals, in order.
    pub fn signals(&self) -> &[SignalInfo] {
        &self.signals
    }

    /// The number of signals.
    pub fn len(&self) -> usize {
        self.signals.len()
    }

    /// Whether the catalogue is empty.
    pub fn is_empty(&self) -> bool {
        self.signals.is_empty()
    }
}

/// The position of a variable in its registry (and in every frame built from it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VarIndex(pub usize);

/// How a variable gets its value each step.
#[derive(Debug, Clone, PartialEq)]
pub enum Derivation {
    /// Copied from the host signal at `index` of the catalogue.
    Source {
        /// The signal's name.
        signal: String,
        /// Its position in the catalogue.
        index: usize,
    },
    /// Computed by a Rhai expression over earlier variables.
    Expr {
        /// The expression text.
        text: String,
        /// The earlier variables it reads.
        reads: Vec<VarIndex>,
    },
}

/// One typed, documented observation variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// The name scripts use (`obs.<name>`).
    pub name: String,
    /// Its type.
    pub ty: VarType,
    /// Its unit (`"1"` or `"-"` for dimensionless).
    pub unit: String,
    /// The documented range `[min, max]`; `None` only for booleans.
    pub range: Option<(f64, f64)>,
    /// What it means.
    pub description: String,
    /// The value used where none is given.
    pub default: Option<f64>,
    /// Where its value comes from.
    pub derivation: Derivation,
    /// The line of its `[[variable]]` table.
    pub line: u32,
}

/// A validated observation registry.
#[derive(Debug, Clone, PartialEq)]
pub struct Registry {
    file: String,
    variables: Vec<Variable>,
    by_name: HashMap<String, VarIndex>,
}

impl Registry {
    /// A registry of already validated `variables` (see `registry_file`).
    pub(crate) fn from_parts(file: String, variables: Vec<Variable>) -> Self {
        let by_name = (0..)
            .zip(&variables)
            .map(|(i, v): (usize, &Variable)| (v.name.clone(), VarIndex(i)))
            .collect();
        Self {
            file,
            variables,
            by_name,
        }
    }

    /// The file the registry was read from.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// All variables, in registry order.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }

    /// The number of variables.
    pub fn len(&self) -> usize {
        self.variables.len()
    }

    /// Whether the registry defines no variable.
    pub fn is_empty(&self) -> bool {
        self.variables.is_empty()
    }

    /// The index of the variable called `name`.
    pub fn index_of(&self, name: &str) -> Option<VarIndex> {
        self.by_name.get(name).copied()
    }

    /// The variable at `index`.
    pub fn get(&self, index: VarIndex) -> &Variable {
        &self.variables[index.0]
    }

    /// The variable called `name`.
    pub fn by_name(&self, name: &str) -> Option<&Variable> {
        self.index_of(name).map(|i| self.get(i))
    }

    /// The registry without the variables a host cannot fill: those whose source
    /// signal `available` refuses, and the `expr` variables that read one of them (at any
    /// depth). Returns it and the names dropped, in registry order. Signal indices are
    /// kept (the host's value slices do not change), `expr` reads renumbered.
    pub fn retain_sources(&self, available: impl Fn(&str) -> bool) -> (Registry, Vec<String>) {
        let mut new_index: Vec<Option<VarIndex>> = Vec::with_capacity(self.variables.len());
        let mut kept = Vec::new();
        let mut dropped = Vec::new();
        for v in &self.variables {
            let keep = match &v.derivation {
                Derivation::Source { signal, .. } => available(signal),
                Derivation::Expr { reads, .. } => reads.iter().all(|r| new_index[r.0].is_some()),
            };
            if !keep {
                new_index.push(None);
                dropped.push(v.name.clone());
                continue;
            }
            let mut v = v.clone();
            if let Derivation::Expr { reads, .. } = &mut v.derivation {
                for r in reads.iter_mut() {
                    *r = new_index[r.0].unwrap_or(*r);
                }
            }
            new_index.push(Some(VarIndex(kept.len())));
            kept.push(v);
        }
        (Registry::from_parts(self.file.clone(), kept), dropped)
    }
}

/// Why `name` cannot name a reward component, or `None` when it can. A component
/// name is an ASCII identifier, `[A-Za-z_][A-Za-z0-9_]*` — so look-alike letters (a
/// Latin and a Cyrillic `a`), separators, quotes and control characters never reach a
/// report, a terminal or a `metrics.csv` header — and is not `total`, the name every
/// report (and `expect.total`) gives the sum of the components. Every runtime applies
/// this one rule.
pub fn component_name_problem(name: &str) -> Option<String> {
    let mut chars = name.chars();
    let head_ok = matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_');
    if !head_ok || !chars.all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Some(format!(
            "component `{}` is not an ASCII identifier: a component name is an ASCII letter or `_` followed by ASCII letters, digits or `_`",
            crate::source_text::escaped(name)
        ));
    }
    (name == "total").then(|| {
        "a component may not be named `total`: reports and `expect.total` use that name for the sum of the components".to_string()
    })
}

/// Whether `s` is a valid Rhai identifier that is not a keyword.
pub fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    let head_ok = matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_');
    head_ok
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !rhai::Token::lookup_symbol_from_syntax(s)
            .is_some_and(|t| t.is_reserved() || t.is_standard_keyword())
}
