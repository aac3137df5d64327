//! Random reward scripts from a grammar: the registry they read, expression trees of
//! every type ([`random_script`], the subset every form must compile), and whole
//! bodies with statements, early returns, maps, arrays, loops, `switch`, methods and
//! recursion ([`rich_script`]) — the differential fuzzer's input.

use super::differential::Rng;
use ogr_sandbox::{Registry, SignalCatalogue, SignalInfo, VarType};
use std::fmt::Write as _;

/// The registry random scripts read: every type, one int range wide enough to overflow.
pub fn random_registry() -> Registry {
    let vars = [
        ("f0", "float", "[0.0, 40.0]"),
        ("f1", "float", "[-5.0, 5.0]"),
        ("f2", "float", "[-1e6, 1e6]"),
        ("f3", "float", "[0.0, 1.0]"),
        ("i0", "int", "[0, 3]"),
        ("i1", "int", "[-5, 5]"),
        ("i2", "int", "[-4611686018427387904, 4611686018427387904]"),
        ("b0", "bool", ""),
        ("b1", "bool", ""),
    ];
    let mut text = String::new();
    for (name, ty, range) in vars {
        let range = if range.is_empty() {
            String::new()
        } else {
            format!("range = {range}\n")
        };
        let _ = write!(text, "[[variable]]\nname = \"{name}\"\ntype = \"{ty}\"\nunit = \"-\"\n{range}description = \"{name}\"\nsource = \"{name}\"\n\n");
    }
    text.push_str("[[variable]]\nname = \"d0\"\ntype = \"float\"\nunit = \"-\"\nrange = [0.0, 10.0]\ndescription = \"derived\"\nexpr = \"f0 / max(f1, 0.1)\"\n");
    let signals = vars.iter().map(|(name, ty, _)| {
        let ty = match *ty {
            "float" => VarType::Float,
            "int" => VarType::Int,
            _ => VarType::Bool,
        };
        SignalInfo::new(*name, ty, "-")
    });
    Registry::parse(&text, "random.toml", &SignalCatalogue::new(signals)).unwrap()
}

#[derive(Clone, Copy, PartialEq)]
pub enum Ty {
    F,
    I,
    B,
}

/// A helper: name, parameter types after `obs`, result type; a method takes no
/// `obs` and no parameters and is called as `x.name()` with `this` a float.
struct Helper {
    name: String,
    params: Vec<Ty>,
    result: Ty,
    method: bool,
}

struct ScriptGen<'a> {
    rng: &'a mut Rng,
    /// Names in scope with their types.
    scope: Vec<(String, Ty)>,
    /// Helpers callable from here (defined earlier).
    helpers: &'a [Helper],
    fresh: usize,
    /// Whether to draw the constructs beyond expressions (see [`rich_script`]).
    rich: bool,
    /// Maps in scope: name and (key, type) entries.
    maps: Vec<(String, Vec<(String, Ty)>)>,
    /// Float arrays in scope: name and length.
    arrays: Vec<(String, usize)>,
    /// Inside a method helper: `this` is a float.
    this: bool,
}

const FLOATS: [&str; 5] = ["f0", "f1", "f2", "f3", "d0"];
const INTS: [&str; 3] = ["i0", "i1", "i2"];
const BOOLS: [&str; 2] = ["b0", "b1"];
const FLOAT_LITS: [&str; 12] = [
    "0.0", "1.0", "0.5", "2.0", "1.5", "10.0", "0.1", "1.0e-300", "1.0e300", "3.0e15", "1.0e-9",
    "7.25",
];
const INT_LITS: [&str; 10] = [
    "0",
    "1",
    "2",
    "3",
    "7",
    "100",
    "4611686018427387904",
    "9223372036854775807",
    "3037000500",
    "1000000007",
];

impl ScriptGen<'_> {
    fn local(&mut self, ty: Ty) -> Option<String> {
        let names: Vec<&String> = self
            .scope
            .iter()
            .filter(|(_, t)| *t == ty)
            .map(|(n, _)| n)
            .collect();
        (!names.is_empty()).then(|| names[self.rng.below(names.len())].clone())
    }

    fn helper_call(&mut self, ty: Ty, depth: u32) -> Option<String> {
        if self.this {
            // A method helper has no `obs` to pass on.
            return None;
        }
        let candidates: Vec<usize> = (0..self.helpers.len())
            .filter(|&k| self.helpers[k].result == ty && !self.helpers[k].method)
            .collect();
        if candidates.is_empty() {
            return None;
        }
        let h = &self.helpers[candidates[self.rng.below(candidates.len())]];
        let (name, params) = (h.name.clone(), h.params.clone());
        let mut args = vec!["obs".to_string()];
        for p in params {
            args.push(self.expr(p, depth));
        }
        Some(format!("{name}({})", args.join(", ")))
    }

    fn expr(&mut self, ty: Ty, depth: u32) -> String {
        if depth == 0 || self.rng.below(4) == 0 {
            return self.leaf(ty);
        }
        let d = depth - 1;
        // One node in 4 (floats), 5 (ints) or 6 (bools) from the rich grammar.
        let rich_odds = match ty {
            Ty::F => 4,
            Ty::I => 5,
            Ty::B => 6,
        };
        if self.rich && self.rng.below(rich_odds) == 0 {
            return match ty {
                Ty::F => self.rich_float(d),
                Ty::I => self.rich_int(d),
                Ty::B => self.rich_bool(d),
            };
        }
        match ty {
            Ty::F => self.float(d),
            Ty::I => self.int(d),
            Ty::B => self.boolean(d),
        }
    }

    /// A literal, a local, or an observation (`this` in a method) of type `ty`.
    fn leaf(&mut self, ty: Ty) -> String {
        let (literals, no_local, in_method, vars): (&[&str], &str, &str, &[&str]) = match ty {
            Ty::F => (&FLOAT_LITS, "0.25", "this", &FLOATS),
            Ty::I => (&INT_LITS, "2", "3", &INTS),
            Ty::B => (&["true", "false"], "obs.b1", "(this > 0.5)", &BOOLS),
        };
        match self.rng.below(4) {
            0 => self.rng.pick(literals).to_string(),
            1 => self.local(ty).unwrap_or_else(|| no_local.into()),
            _ if self.this => in_method.into(),
            _ => format!("obs.{}", self.rng.pick(vars)),
        }
    }

    fn float(&mut self, d: u32) -> String {
        match self.rng.below(16) {
            0..=2 => {
                let op = *self.rng.pick(&["+", "-", "*", "/", "%", "**"]);
                let (a, b) = (self.expr(Ty::F, d), self.expr(Ty::F, d));
                format!("({a} {op} {b})")
            }
            3 => {
                // Mixed int and float: the int side converts.
                let op = *self.rng.pick(&["+", "-", "*", "/"]);
                let (a, b) = (self.expr(Ty::I, d), self.expr(Ty::F, d));
                if self.rng.below(2) == 0 {
                    format!("({a} {op} {b})")
                } else {
                    format!("({b} {op} {a})")
                }
            }
            4 => format!("-({})", self.expr(Ty::F, d)),
            5 | 6 => {
                let f = *self.rng.pick(&[
                    "abs", "sqrt", "exp", "ln", "sin", "cos", "tan", "tanh", "floor", "ceil",
                    "ceiling", "round",
                ]);
                format!("{f}({})", self.expr(Ty::F, d))
            }
            7 => {
                let f = *self.rng.pick(&["min", "max"]);
                let a = self.expr(Ty::F, d);
                let b = if self.rng.below(3) == 0 {
                    self.expr(Ty::I, d)
                } else {
                    self.expr(Ty::F, d)
                };
                format!("{f}({a}, {b})")
            }
            8 => {
                let (x, lo, hi) = (
                    self.expr(Ty::F, d),
                    self.expr(Ty::F, d),
                    self.expr(Ty::F, d),
                );
                format!("clamp({x}, {lo}, {hi})")
            }
            9 => format!("powf({}, {})", self.expr(Ty::F, d), self.expr(Ty::F, d)),
            10 | 11 => {
                let c = self.expr(Ty::B, d);
                let (a, b) = (self.expr(Ty::F, d), self.expr(Ty::F, d));
                // Rhai's optimiser splices a block that is a whole branch into the
                // branch, which the lowering does not take; keep it an operand.
                let (a, b) = (unblock(a), unblock(b));
                format!("if {c} {{ {a} }} else {{ {b} }}")
            }
            12 => {
                let name = format!("t{}", self.fresh);
                self.fresh += 1;
                let value = self.expr(Ty::F, d);
                self.scope.push((name.clone(), Ty::F));
                let body = self.expr(Ty::F, d);
                self.scope.pop();
                let op = *self.rng.pick(&["+", "-", "*"]);
                format!("({{ let {name} = {value}; ({name} {op} {body}) }})")
            }
            13 => self
                .helper_call(Ty::F, d)
                .unwrap_or_else(|| format!("obs.{}", FLOATS[0])),
            _ => format!("obs.{}", self.rng.pick(&FLOATS)),
        }
    }

    fn int(&mut self, d: u32) -> String {
        match self.rng.below(12) {
            0..=3 => {
                let op = *self.rng.pick(&["+", "-", "*", "/", "%"]);
                let (a, b) = (self.expr(Ty::I, d), self.expr(Ty::I, d));
                format!("({a} {op} {b})")
            }
            4 => format!("-({})", self.expr(Ty::I, d)),
            5 => format!("abs({})", self.expr(Ty::I, d)),
            6 => {
                let f = *self.rng.pick(&["min", "max"]);
                format!("{f}({}, {})", self.expr(Ty::I, d), self.expr(Ty::I, d))
            }
            7 => format!(
                "clamp({}, {}, {})",
                self.expr(Ty::I, d),
                self.expr(Ty::I, d),
                self.expr(Ty::I, d)
            ),
            8 | 9 => {
                let c = self.expr(Ty::B, d);
                let (a, b) = (self.expr(Ty::I, d), self.expr(Ty::I, d));
                format!("if {c} {{ {a} }} else {{ {b} }}")
            }
            10 => self
                .helper_call(Ty::I, d)
                .unwrap_or_else(|| "obs.i2".into()),
            // i64::MIN, which has no literal.
            _ => "(-9223372036854775807 - 1)".into(),
        }
    }

    fn boolean(&mut self, d: u32) -> String {
        let cmp = *self.rng.pick(&["==", "!=", "<", "<=", ">", ">="]);
        match self.rng.below(10) {
            0 => format!("!({})", self.expr(Ty::B, d)),
            1 | 2 => {
                let op = *self.rng.pick(&["&&", "||"]);
                format!("({} {op} {})", self.expr(Ty::B, d), self.expr(Ty::B, d))
            }
            3..=5 => format!("({} {cmp} {})", self.expr(Ty::F, d), self.expr(Ty::F, d)),
            6 => format!("({} {cmp} {})", self.expr(Ty::I, d), self.expr(Ty::I, d)),
            7 => format!("({} {cmp} {})", self.expr(Ty::I, d), self.expr(Ty::F, d)),
            8 => {
                let op = *self.rng.pick(&["==", "!="]);
                format!("({} {op} {})", self.expr(Ty::B, d), self.expr(Ty::B, d))
            }
            _ => {
                let c = self.expr(Ty::B, d);
                let (a, b) = (self.expr(Ty::B, d), self.expr(Ty::B, d));
                format!("if {c} {{ {a} }} else {{ {b} }}")
            }
        }
    }
}

/// A block expression as the operand of a multiplication by one.
fn unblock(e: String) -> String {
    if e.starts_with("({") {
        format!("(1.0 * {e})")
    } else {
        e
    }
}

/// One random script: up to three helpers (each may call the earlier ones), `let`s of
/// every type, then a map literal of two to seven float and int components.
pub fn random_script(rng: &mut Rng) -> String {
    let mut out = String::new();
    let mut helpers: Vec<Helper> = Vec::new();
    for k in 0..rng.below(4) {
        let params: Vec<Ty> = (0..rng.below(3))
            .map(|_| *rng.pick(&[Ty::F, Ty::I, Ty::B]))
            .collect();
        let result = *rng.pick(&[Ty::F, Ty::F, Ty::I, Ty::B]);
        let names: Vec<String> = (0..params.len()).map(|p| format!("p{p}")).collect();
        let body = {
            let mut g = ScriptGen {
                rng,
                scope: names.iter().cloned().zip(params.iter().copied()).collect(),
                helpers: &helpers,
                fresh: 0,
                rich: false,
                maps: Vec::new(),
                arrays: Vec::new(),
                this: false,
            };
            let mut body = String::new();
            if g.rng.below(2) == 0 {
                let v = g.expr(Ty::F, 2);
                let _ = write!(body, "let h = {v}; ");
                g.scope.push(("h".into(), Ty::F));
            }
            body + unblock(g.expr(result, 3)).as_str()
        };
        let mut params_text = vec!["obs".to_string()];
        params_text.extend(names);
        let _ = writeln!(out, "fn helper{k}({}) {{ {body} }}", params_text.join(", "));
        helpers.push(Helper {
            name: format!("helper{k}"),
            params,
            result,
            method: false,
        });
    }
    let mut g = ScriptGen {
        rng,
        scope: Vec::new(),
        helpers: &helpers,
        fresh: 0,
        rich: false,
        maps: Vec::new(),
        arrays: Vec::new(),
        this: false,
    };
    out.push_str("fn reward(obs) {\n");
    for k in 0..g.rng.below(4) {
        let ty = *g.rng.pick(&[Ty::F, Ty::I, Ty::B]);
        let v = g.expr(ty, 3);
        let _ = writeln!(out, "    let v{k} = {v};");
        g.scope.push((format!("v{k}"), ty));
    }
    // One component reads the observation, so the optimiser cannot fold the map away.
    out.push_str("    #{\n        base: obs.f1,\n");
    for k in 0..2 + g.rng.below(6) {
        let ty = if g.rng.below(4) == 0 { Ty::I } else { Ty::F };
        let v = g.expr(ty, 4);
        let _ = writeln!(out, "        c{k}: {v},");
    }
    out.push_str("    }\n}\n");
    out
}

// ------------------------------------------------------------ the rich grammar

impl ScriptGen<'_> {
    /// A float from a construct beyond plain expressions.
    fn rich_float(&mut self, d: u32) -> String {
        match self.rng.below(15) {
            0 => format!("({}).abs()", self.expr(Ty::F, d)),
            1 => {
                let f = *self.rng.pick(&["min", "max"]);
                format!("({}).{f}({})", self.expr(Ty::F, d), self.expr(Ty::F, d))
            }
            2 => format!(
                "({}) ** {}",
                self.expr(Ty::F, d),
                self.rng.pick(&["2", "3", "0", "-1"])
            ),
            3 => format!("({}) ** ({})", self.expr(Ty::I, d), self.expr(Ty::F, d)),
            4 => format!("({}).to_float()", self.expr(Ty::I, d)),
            5 => format!(
                "({}).{}",
                self.expr(Ty::F, d),
                self.rng
                    .pick(&["floor", "ceiling", "round", "int", "fraction"])
            ),
            6 | 7 => match self.maps.is_empty() {
                true => "0.75".into(),
                false => {
                    let (m, keys) = self.maps[self.rng.below(self.maps.len())].clone();
                    let floats: Vec<&String> = keys
                        .iter()
                        .filter(|(_, t)| *t == Ty::F)
                        .map(|(k, _)| k)
                        .collect();
                    match (floats.is_empty(), self.rng.below(3)) {
                        (true, _) => format!("({m}.absent ?? 1.5)"),
                        (false, 0) => {
                            format!("({m}?.{} ?? 2.0)", floats[self.rng.below(floats.len())])
                        }
                        (false, 1) => format!("({m}.nope ?? {})", self.expr(Ty::F, d)),
                        (false, _) => format!("{m}.{}", floats[self.rng.below(floats.len())]),
                    }
                }
            },
            8 => match self.arrays.is_empty() {
                true => "1.25".into(),
                false => {
                    let (a, len) = self.arrays[self.rng.below(self.arrays.len())].clone();
                    let k = self.rng.below(len + 1) as i64 - (self.rng.below(2) * len) as i64;
                    format!("{a}[{k}]")
                }
            },
            9 => match self.arrays.is_empty() {
                true => "1.5".into(),
                false => {
                    // An index known only at run time: `obs.i0` is 0..=3 (or an edge).
                    let (a, _) = self.arrays[self.rng.below(self.arrays.len())].clone();
                    format!("{a}[obs.i0]")
                }
            },
            10 if self.this => format!("(this * {})", self.expr(Ty::F, d)),
            10 | 11 => {
                let helpers: Vec<String> = self
                    .helpers
                    .iter()
                    .filter(|h| h.method)
                    .map(|h| h.name.clone())
                    .collect();
                if helpers.is_empty() {
                    format!("atan({}, {})", self.expr(Ty::F, d), self.expr(Ty::F, d))
                } else {
                    let h = helpers[self.rng.below(helpers.len())].clone();
                    format!("({}).{h}()", self.expr(Ty::F, d))
                }
            }
            12 => format!(
                "{}({})",
                self.rng.pick(&[
                    "log",
                    "sinh",
                    "cosh",
                    "atan",
                    "asin",
                    "acos",
                    "to_degrees",
                    "to_radians"
                ]),
                self.expr(Ty::F, d)
            ),
            13 if !self.this => {
                // `shape` (every rich script has it) through a constant `Fn`.
                let (a, b) = (self.expr(Ty::F, d), self.expr(Ty::F, d));
                match self.rng.below(2) {
                    0 => format!("Fn(\"shape\").call({a}, {b})"),
                    _ => format!("call(Fn(\"shape\"), {a}, {b})"),
                }
            }
            _ => format!("hypot({}, {})", self.expr(Ty::F, d), self.expr(Ty::F, d)),
        }
    }

    /// An int from a construct beyond plain expressions.
    fn rich_int(&mut self, d: u32) -> String {
        match self.rng.below(6) {
            0 => format!("({}).to_int()", self.expr(Ty::F, d)),
            1 => format!("({}).sign()", self.expr(Ty::F, d)),
            2 => format!(
                "({}) ** {}",
                self.expr(Ty::I, d),
                self.rng.pick(&["2", "3", "0", "-1", "63", "obs.i1"])
            ),
            3 => format!("({}).sign()", self.expr(Ty::I, d)),
            4 => {
                let x = self.expr(Ty::I, d);
                let (a, b, c) = (
                    self.expr(Ty::I, d),
                    self.expr(Ty::I, d),
                    self.expr(Ty::I, d),
                );
                format!("{{ switch {x} {{ 0 => {a}, 1 | 2 => {b}, 3..=7 => {c}, _ => 5 }} }}")
            }
            _ => format!("({}).max({})", self.expr(Ty::I, d), self.expr(Ty::I, d)),
        }
    }

    /// A bool from a construct beyond plain expressions.
    fn rich_bool(&mut self, d: u32) -> String {
        match self.rng.below(4) {
            0 => format!(
                "({}).{}",
                self.expr(Ty::F, d),
                self.rng
                    .pick(&["is_nan", "is_finite", "is_infinite", "is_zero"])
            ),
            1 => format!(
                "({}).{}",
                self.expr(Ty::I, d),
                self.rng.pick(&["is_odd", "is_even", "is_zero"])
            ),
            2 => format!("({} & {})", self.expr(Ty::B, d), self.expr(Ty::B, d)),
            _ => format!("({} > {})", self.expr(Ty::B, d), self.expr(Ty::B, d)),
        }
    }

    /// Forgets what a block declared (its scope ends).
    /// Ends and a step of a short stepped range, many at the edges of `i64`.
    fn stepped_range(&mut self) -> (String, String, String) {
        let (max, min) = (i64::MAX, i64::MIN);
        let r = self.rng.below(12) as i64;
        let s = 1 + self.rng.below(5) as i64;
        let (from, to, step) = match self.rng.below(7) {
            0 => (max - r, max, s),
            1 => (min + r, min, -s),
            2 => (r, -(self.rng.below(9) as i64), -s),
            3 => (-r, self.rng.below(9) as i64, s),
            4 => (max - r, max - self.rng.below(3) as i64, s),
            5 => (min + r, max, max - r),
            _ => (-r, max, max / 2 + r),
        };
        // Negative literals in parentheses, as a model would write them.
        let lit = |v: i64| {
            if v == min {
                format!("({} - 1)", min + 1)
            } else if v < 0 {
                format!("({v})")
            } else {
                v.to_string()
            }
        };
        (lit(from), lit(to), lit(step))
    }

    fn leave(&mut self, (scope, maps, arrays): (usize, usize, usize)) {
        self.scope.truncate(scope);
        self.maps.truncate(maps);
        self.arrays.truncate(arrays);
    }

    fn fresh(&mut self, prefix: &str) -> String {
        self.fresh += 1;
        format!("{prefix}{}", self.fresh)
    }

    /// A variable of `ty` in scope, if any.
    fn var(&mut self, ty: Ty) -> Option<String> {
        self.local(ty)
    }

    /// Statements of a block: `n` of them, nested up to `depth`, written to `out`.
    /// `guard` is the map a reward returns early (`None` in helpers, which return
    /// `ret`-typed values).
    fn statements(&mut self, n: usize, depth: u32, out: &mut String, ret: Ret<'_>) {
        for _ in 0..n {
            self.statement(depth, out, ret);
        }
    }

    fn statement(&mut self, depth: u32, out: &mut String, ret: Ret<'_>) {
        let e = 2;
        match self.rng.below(if depth == 0 { 4 } else { 18 }) {
            0 => {
                let ty = *self.rng.pick(&[Ty::F, Ty::F, Ty::I, Ty::B]);
                let name = self.fresh("v");
                let v = self.expr(ty, e);
                let _ = writeln!(out, "let {name} = {v};");
                self.scope.push((name, ty));
            }
            1 => {
                let ty = *self.rng.pick(&[Ty::F, Ty::I, Ty::B]);
                match self.var(ty) {
                    Some(name) => {
                        let v = self.expr(ty, e);
                        let _ = writeln!(out, "{name} = {v};");
                    }
                    None => {
                        let v = self.expr(Ty::F, e);
                        let _ = writeln!(out, "let unused = {v};");
                    }
                }
            }
            2 => {
                let (ty, op) = *self.rng.pick(&[
                    (Ty::F, "+="),
                    (Ty::F, "-="),
                    (Ty::F, "*="),
                    (Ty::I, "+="),
                    (Ty::I, "*="),
                    (Ty::F, "/="),
                ]);
                if let Some(name) = self.var(ty) {
                    let v = self.expr(ty, e);
                    let _ = writeln!(out, "{name} {op} {v};");
                }
            }
            3 => {
                if let Some((m, keys)) = self.maps.last().cloned() {
                    let (k, ty) = keys[self.rng.below(keys.len())].clone();
                    let v = self.expr(ty, e);
                    let op = if ty == Ty::F && self.rng.below(2) == 0 {
                        "+="
                    } else {
                        "="
                    };
                    let _ = writeln!(out, "{m}.{k} {op} {v};");
                }
            }
            4 | 5 => {
                let c = self.expr(Ty::B, e);
                let marks = (self.scope.len(), self.maps.len(), self.arrays.len());
                let _ = writeln!(out, "if {c} {{");
                let n = 1 + self.rng.below(3);
                self.statements(n, depth - 1, out, ret);
                self.leave(marks);
                if self.rng.below(2) == 0 {
                    out.push_str("} else {\n");
                    let n = 1 + self.rng.below(3);
                    self.statements(n, depth - 1, out, ret);
                    self.leave(marks);
                }
                out.push_str("}\n");
            }
            6 => {
                // An early return.
                let c = self.expr(Ty::B, e);
                let value = match ret {
                    Ret::Map(keys) => {
                        let mut entries = Vec::new();
                        for k in keys {
                            if self.rng.below(3) > 0 {
                                entries.push(format!("{k}: {}", self.expr(Ty::F, e)));
                            }
                        }
                        format!("#{{ {} }}", entries.join(", "))
                    }
                    Ret::Value(ty) => self.expr(ty, e),
                };
                let _ = writeln!(out, "if {c} {{ return {value}; }}");
            }
            7 => {
                // A loop over a constant range or an array literal, accumulating.
                let acc = self.fresh("acc");
                let _ = writeln!(out, "let {acc} = 0.0;");
                let var = self.fresh("x");
                let (head, ty) = match self.rng.below(4) {
                    0 => (format!("{var} in 0..{}", self.rng.below(5)), Ty::I),
                    3 => {
                        // A stepped range, its step from a `let`, at the edges where
                        // `from + step` overflows (Rhai stops there).
                        let (from, to, step) = self.stepped_range();
                        let k = self.fresh("k");
                        let _ = writeln!(out, "let {k} = {step};");
                        (format!("{var} in range({from}, {to}, {k})"), Ty::I)
                    }
                    1 => (
                        format!(
                            "({var}, k) in [{}, {}, {}]",
                            self.expr(Ty::F, 1),
                            self.expr(Ty::F, 1),
                            self.expr(Ty::F, 1)
                        ),
                        Ty::F,
                    ),
                    _ => match self.arrays.last().cloned() {
                        Some((a, _)) => (format!("{var} in {a}"), Ty::F),
                        None => (format!("{var} in 1..=3"), Ty::I),
                    },
                };
                let mark = self.scope.len();
                self.scope.push((var.clone(), ty));
                let body = self.expr(Ty::F, 2);
                let _ = writeln!(out, "for {head} {{ {acc} += {body}; }}");
                self.scope.truncate(mark);
                self.scope.push((acc, Ty::F));
            }
            8 => {
                // `switch` as a statement assigning a variable.
                if let Some(name) = self.var(Ty::F) {
                    let x = self.expr(Ty::I, 1);
                    let (a, b, c, dflt) = (
                        self.expr(Ty::F, 1),
                        self.expr(Ty::F, 1),
                        self.expr(Ty::F, 1),
                        self.expr(Ty::F, 1),
                    );
                    let guard = self.expr(Ty::B, 1);
                    let _ = writeln!(
                        out,
                        "switch {x} {{ 0 => {{ {name} = {a}; }}, 1 if {guard} => {{ {name} = {b}; }}, 2..=4 => {{ {name} += {c}; }}, _ => {{ {name} = {dflt}; }} }}"
                    );
                }
            }
            9 => {
                // A map or an array, built up and read later.
                if self.rng.below(2) == 0 {
                    let name = self.fresh("m");
                    let keys: Vec<(String, Ty)> = (0..1 + self.rng.below(3))
                        .map(|k| (format!("k{k}"), *self.rng.pick(&[Ty::F, Ty::F, Ty::I])))
                        .collect();
                    let entries: Vec<String> = keys
                        .iter()
                        .map(|(k, t)| format!("{k}: {}", self.expr(*t, 1)))
                        .collect();
                    let _ = writeln!(out, "let {name} = #{{ {} }};", entries.join(", "));
                    // Sometimes merged with one before it (`+`: its keys win).
                    let keys = match self.maps.last().cloned() {
                        Some((other, mut theirs)) if self.rng.below(2) == 0 => {
                            let _ = writeln!(out, "{name} = {other} + {name};");
                            theirs.retain(|(k, _)| !keys.iter().any(|(j, _)| j == k));
                            theirs.extend(keys);
                            theirs
                        }
                        _ => keys,
                    };
                    self.maps.push((name, keys));
                } else {
                    let name = self.fresh("a");
                    let len = 1 + self.rng.below(4);
                    let items: Vec<String> = (0..len).map(|_| self.expr(Ty::F, 1)).collect();
                    let _ = writeln!(out, "let {name} = [{}];", items.join(", "));
                    self.arrays.push((name, len));
                }
            }
            11 => self.pushed_array(out),
            12 => self.printed(out),
            13 => self.while_loop(out),
            14 => self.controlled_loop(out, ret),
            15 => self.bool_switch(out),
            16 => self.int_or_float(out),
            _ => {
                // A guard that throws.
                let c = self.expr(Ty::B, 1);
                let _ = writeln!(out, "if {c} && {c} {{ throw \"rejected\"; }}");
            }
        }
    }

    /// `let a = []; a.push(..)` zero to three times (ints and floats, some under an
    /// `if` of equal lengths), then a loop over it.
    fn pushed_array(&mut self, out: &mut String) {
        let a = self.fresh("arr");
        let acc = self.fresh("acc");
        let _ = writeln!(out, "let {a} = [];\nlet {acc} = 0.0;");
        for _ in 0..self.rng.below(4) {
            let ty = *self.rng.pick(&[Ty::F, Ty::F, Ty::I]);
            let v = self.expr(ty, 2);
            if self.rng.below(3) == 0 {
                let (c, w) = (self.expr(Ty::B, 1), self.expr(ty, 1));
                let _ = writeln!(out, "if {c} {{ {a}.push({v}); }} else {{ {a}.push({w}); }}");
            } else {
                let _ = writeln!(out, "{a}.push({v});");
            }
        }
        let x = self.fresh("x");
        let _ = writeln!(out, "for {x} in {a} {{ {acc} += {x}; }}");
        self.scope.push((acc, Ty::F));
    }

    /// `print` and `debug` of text built from values (their faults still count).
    fn printed(&mut self, out: &mut String) {
        let (f, i, b) = (
            self.expr(Ty::F, 2),
            self.expr(Ty::I, 2),
            self.expr(Ty::B, 1),
        );
        match self.rng.below(3) {
            0 => {
                let _ = writeln!(out, "print(\"f \" + {f} + \" i \" + {i});");
            }
            1 => {
                let _ = writeln!(out, "print(`${{{f}}} and ${{{i}}} / ${{{b}}}`);");
            }
            _ => {
                let _ = writeln!(out, "debug({i});\nprint({b});");
            }
        }
    }

    /// A `while` or `loop` with a constant trip count (0 to 4), accumulating.
    fn while_loop(&mut self, out: &mut String) {
        let (w, acc) = (self.fresh("w"), self.fresh("acc"));
        let n = self.rng.below(5);
        let _ = writeln!(out, "let {w} = 0;\nlet {acc} = 0.0;");
        let mark = self.scope.len();
        self.scope.push((w.clone(), Ty::I));
        let body = self.expr(Ty::F, 2);
        self.scope.truncate(mark);
        if self.rng.below(2) == 0 {
            let _ = writeln!(out, "while {w} < {n} {{ {acc} += {body}; {w} += 1; }}");
        } else {
            let _ = writeln!(
                out,
                "loop {{ if {w} >= {n} {{ break; }} {w} += 1; {acc} += {body}; }}"
            );
        }
        self.scope.push((acc, Ty::F));
    }

    /// A loop whose body may `continue`, `break` or `return` (on a run-time or a
    /// constant condition), in the middle of the body or in a nested block.
    fn controlled_loop(&mut self, out: &mut String, ret: Ret<'_>) {
        let (x, acc) = (self.fresh("x"), self.fresh("acc"));
        let n = 1 + self.rng.below(4);
        let _ = writeln!(out, "let {acc} = 0.0;");
        let mark = self.scope.len();
        self.scope.push((x.clone(), Ty::I));
        let mut body = String::new();
        for _ in 0..1 + self.rng.below(3) {
            let c = if self.rng.below(2) == 0 {
                format!("{x} == {}", self.rng.below(n + 1))
            } else {
                self.expr(Ty::B, 1)
            };
            let what = match self.rng.below(4) {
                0 => "break;".to_string(),
                1 => {
                    let v = match ret {
                        Ret::Map(keys) => format!("#{{ {}: {} }}", keys[0], self.expr(Ty::F, 1)),
                        Ret::Value(ty) => self.expr(ty, 1),
                    };
                    format!("return {v};")
                }
                _ => "continue;".to_string(),
            };
            let step = self.expr(Ty::F, 1);
            if self.rng.below(3) == 0 {
                let _ = write!(
                    body,
                    "{{ {acc} += 0.5; if {c} {{ {what} }} }} {acc} += {step}; "
                );
            } else {
                let _ = write!(body, "if {c} {{ {acc} -= 1.0; {what} }} {acc} += {step}; ");
            }
        }
        self.scope.truncate(mark);
        let _ = writeln!(out, "for {x} in 0..{n} {{ {body}}}");
        self.scope.push((acc, Ty::F));
    }

    /// `switch` on a bool: as a statement, or as an expression with `_`.
    fn bool_switch(&mut self, out: &mut String) {
        let b = self.expr(Ty::B, 1);
        let (t, f) = (self.expr(Ty::F, 1), self.expr(Ty::F, 1));
        let name = self.fresh("s");
        if self.rng.below(2) == 0 {
            let _ = writeln!(
                out,
                "let {name} = 0.0;\nswitch {b} {{ true => {{ {name} = {t}; }}, false => {{ {name} -= {f}; }} }}"
            );
        } else {
            let _ = writeln!(out, "let {name} = switch {b} {{ true => {t}, _ => {f} }};");
        }
        self.scope.push((name, Ty::F));
    }

    /// An int on one path and a float on another, read where Rhai converts the int
    /// (beside a float, `max` with a float, as a float), beside ints (each path with
    /// its own type: int division, checked arithmetic), or in `in` of an array.
    fn int_or_float(&mut self, out: &mut String) {
        let (c, i, f) = (
            self.expr(Ty::B, 1),
            self.expr(Ty::I, 1),
            self.expr(Ty::F, 1),
        );
        let n = self.fresh("n");
        let v = self.fresh("v");
        let (g, k) = (self.expr(Ty::F, 1), self.expr(Ty::I, 1));
        let _ = writeln!(
            out,
            "let {n} = 0.0;\nif {c} {{ {n} = {i}; }} else {{ {n} += {f}; }}"
        );
        let read = match self.rng.below(7) {
            // Beside ints: each path computes with its own type.
            4 => format!("({n} - {k}) * 0.5"),
            5 => format!("if {n} >= {k} {{ abs({n}) * 1.0 }} else {{ ({n} / {k}) * {g} }}"),
            6 => format!("max({n}, {k}) + 0.0"),
            0 => format!("{n} * {g}"),
            1 => format!("max({n}, {g})"),
            2 => format!(
                "if ({k}) in [0, 1, {}] {{ {n} + 1.5 }} else {{ {g} }}",
                self.rng.pick(&INT_LITS)
            ),
            _ => format!("if ({g}) in [0.5, -0.0, {k}] {{ {n} - 0.5 }} else {{ {n} / {g} }}"),
        };
        let _ = writeln!(out, "let {v} = {read};");
        self.scope.push((v, Ty::F));
    }
}

/// What a function's early returns return.
#[derive(Clone, Copy)]
enum Ret<'a> {
    /// `reward`: maps of some of these components.
    Map(&'a [String]),
    /// A helper: a value of this type.
    Value(Ty),
}

/// A random script from the whole grammar: helpers with statements and early
/// returns (some called as methods with `this`, one recursive), then a `reward` body
/// of statements (bindings, assignments, `op=`, `if` statements, early returns of
/// maps, loops over ranges and arrays, `switch` on ints and bools, maps and arrays
/// built up — `push`, map `+` — `throw`, `print` / `debug`, `while` / `loop` with
/// constant trip counts, `continue` / `break` / `return` inside loops, `in`, a value
/// int on one path and float on another, `Fn("shape").call(..)`) ending in a map
/// literal or in a map built in a variable.
pub fn rich_script(rng: &mut Rng) -> String {
    let mut out = String::new();
    let mut helpers: Vec<Helper> = Vec::new();
    // Called through function pointers (`obs` cannot be passed to `call`).
    out.push_str("fn shape(x, k) { if x > k { x - k } else { k * 0.5 } }\n");
    if rng.below(3) == 0 {
        // A recursive helper, bounded by a constant or by an observation.
        out.push_str("fn rec(x, n) { if n <= 0 { x } else { 0.5 * rec(x, n - 1) + 1.0 } }\n");
    }
    for k in 0..rng.below(4) {
        let method = rng.below(3) == 0;
        let params: Vec<Ty> = if method {
            Vec::new()
        } else {
            (0..rng.below(3))
                .map(|_| *rng.pick(&[Ty::F, Ty::I, Ty::B]))
                .collect()
        };
        let result = if method {
            Ty::F
        } else {
            *rng.pick(&[Ty::F, Ty::F, Ty::I, Ty::B])
        };
        let names: Vec<String> = (0..params.len()).map(|p| format!("p{p}")).collect();
        let body = {
            let mut g = ScriptGen {
                rng,
                scope: names.iter().cloned().zip(params.iter().copied()).collect(),
                helpers: &helpers,
                fresh: 0,
                rich: true,
                maps: Vec::new(),
                arrays: Vec::new(),
                this: method,
            };
            let mut body = String::new();
            let n = g.rng.below(3);
            g.statements(n, 2, &mut body, Ret::Value(result));
            let body = body + unblock(g.expr(result, 3)).as_str();
            if method {
                without_obs(&body)
            } else {
                body
            }
        };
        let name = format!("helper{k}");
        let mut params_text = if method {
            Vec::new()
        } else {
            vec!["obs".to_string()]
        };
        params_text.extend(names);
        let _ = writeln!(out, "fn {name}({}) {{\n{body}\n}}", params_text.join(", "));
        helpers.push(Helper {
            name,
            params,
            result,
            method,
        });
    }
    let keys: Vec<String> = (0..2 + rng.below(5)).map(|k| format!("c{k}")).collect();
    let mut g = ScriptGen {
        rng,
        scope: Vec::new(),
        helpers: &helpers,
        fresh: 0,
        rich: true,
        maps: Vec::new(),
        arrays: Vec::new(),
        this: false,
    };
    out.push_str("fn reward(obs) {\n");
    if out.contains("fn rec(") {
        let n = if g.rng.below(2) == 0 {
            "obs.i0".to_string()
        } else {
            g.rng.below(20).to_string()
        };
        let _ = writeln!(out, "let r = rec(obs.f3, {n});");
        g.scope.push(("r".into(), Ty::F));
    }
    let n = 1 + g.rng.below(6);
    g.statements(n, 3, &mut out, Ret::Map(&keys));
    let mut entries = vec!["base: obs.f1".to_string()];
    for k in &keys {
        let ty = if g.rng.below(4) == 0 { Ty::I } else { Ty::F };
        entries.push(format!("{k}: {}", g.expr(ty, 4)));
    }
    if g.rng.below(3) == 0 {
        // Built in a variable, updated, returned.
        let _ = writeln!(out, "let out = #{{ {} }};", entries.join(", "));
        let _ = writeln!(out, "out.{} = {};", keys[0], g.expr(Ty::F, 2));
        out.push_str("out\n}\n");
    } else {
        let _ = writeln!(out, "#{{ {} }}\n}}", entries.join(",\n"));
    }
    out
}

/// A method helper's body with every observation read replaced (it has no `obs`).
fn without_obs(body: &str) -> String {
    let mut out = body.to_string();
    for (names, with) in [
        (&FLOATS[..], "this"),
        (&INTS[..], "3"),
        (&BOOLS[..], "true"),
    ] {
        for n in names {
            out = out.replace(&format!("obs.{n}"), with);
        }
    }
    out
}
