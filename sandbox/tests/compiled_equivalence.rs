//! Rhai compiled to WebAssembly gives the interpreter's answers.
//!
//! For every example reward (10 000 frames each) and for at least 240 random scripts of the
//! compiled subset (5 000 frames each, to keep the suite fast), the compiled program,
//! the lowered program and the interpreter are run on the same frames — in-range
//! values, range ends, signed zeros, huge, tiny, infinite and NaN values. Results
//! must be bit-identical (the transcendentals are host calls into the same Rust
//! functions, so there is no tolerance anywhere) and failures must have the same
//! class and component; against the lowered form, the same message and position too.

mod common;
use common::differential::{run_forms, Rng, Tally};
use common::shipped_registry;
use ogr_sandbox::{
    EvalError, Frame, FrameBuilder, Limits, Registry, RewardProgram, ScriptSource, SignalCatalogue,
    SignalInfo, VarIndex, VarType,
};
use std::fmt::Write as _;

// ---------------------------------------------------------------- the examples

#[test]
fn every_example_reward_is_compiled_and_agrees_on_10000_frames() {
    let registry = shipped_registry();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/rewards");
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 2);
    let mut tally = Tally::default();
    for (k, path) in paths.iter().enumerate() {
        let src = std::fs::read_to_string(path).unwrap();
        run_forms(
            &src,
            &registry,
            10_000,
            0x2545_F491_4F6C_DD1D + k as u64,
            &mut tally,
        );
    }
    assert_eq!(tally.scripts, paths.len(), "{:?}", tally.first);
    tally.assert_clean("examples");
    assert_eq!(tally.compiled, tally.scripts, "every example is compiled");
}

// ---------------------------------------------------------- random scripts

/// The registry random scripts read: every type, one int range wide enough to overflow.
fn random_registry() -> Registry {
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
    let signals = vars.iter().map(|(name, ty, _)| SignalInfo {
        name: (*name).into(),
        ty: match *ty {
            "float" => VarType::Float,
            "int" => VarType::Int,
            _ => VarType::Bool,
        },
        unit: "-".into(),
    });
    Registry::parse(&text, "random.toml", &SignalCatalogue::new(signals)).unwrap()
}

#[derive(Clone, Copy, PartialEq)]
enum Ty {
    F,
    I,
    B,
}

/// A helper: name, parameter types after `obs`, result type.
struct Helper {
    name: String,
    params: Vec<Ty>,
    result: Ty,
}

struct ScriptGen<'a> {
    rng: &'a mut Rng,
    /// Names in scope with their types.
    scope: Vec<(String, Ty)>,
    /// Helpers callable from here (defined earlier).
    helpers: &'a [Helper],
    fresh: usize,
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
        let candidates: Vec<usize> = (0..self.helpers.len())
            .filter(|&k| self.helpers[k].result == ty)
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
        let leaf = depth == 0 || self.rng.below(4) == 0;
        match ty {
            Ty::F => self.float(depth, leaf),
            Ty::I => self.int(depth, leaf),
            Ty::B => self.boolean(depth, leaf),
        }
    }

    fn float(&mut self, depth: u32, leaf: bool) -> String {
        if leaf {
            return match self.rng.below(4) {
                0 => self.rng.pick(&FLOAT_LITS).to_string(),
                1 => self.local(Ty::F).unwrap_or_else(|| "0.25".into()),
                _ => format!("obs.{}", self.rng.pick(&FLOATS)),
            };
        }
        let d = depth - 1;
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

    fn int(&mut self, depth: u32, leaf: bool) -> String {
        if leaf {
            return match self.rng.below(4) {
                0 => self.rng.pick(&INT_LITS).to_string(),
                1 => self.local(Ty::I).unwrap_or_else(|| "2".into()),
                _ => format!("obs.{}", self.rng.pick(&INTS)),
            };
        }
        let d = depth - 1;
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

    fn boolean(&mut self, depth: u32, leaf: bool) -> String {
        if leaf {
            return match self.rng.below(4) {
                0 => self.rng.pick(&["true", "false"]).to_string(),
                1 => self.local(Ty::B).unwrap_or_else(|| "obs.b1".into()),
                _ => format!("obs.{}", self.rng.pick(&BOOLS)),
            };
        }
        let d = depth - 1;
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
fn random_script(rng: &mut Rng) -> String {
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
        });
    }
    let mut g = ScriptGen {
        rng,
        scope: Vec::new(),
        helpers: &helpers,
        fresh: 0,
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

/// Scripts and frames per script for the random part.
const RANDOM_SCRIPTS: usize = 240;
const RANDOM_FRAMES: usize = 5_000;
/// Scripts drawn beyond those, for the few Rhai refuses.
const RANDOM_SPARE: usize = 20;

#[test]
fn random_scripts_of_the_subset_are_compiled_and_agree() {
    let registry = random_registry();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let scripts: Vec<String> = (0..RANDOM_SCRIPTS + RANDOM_SPARE)
        .map(|_| random_script(&mut rng))
        .collect();
    // Two workers: the interpreter is the slow part.
    let tallies: Vec<Tally> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|w| {
                let (scripts, registry) = (&scripts, &registry);
                s.spawn(move || {
                    let mut tally = Tally::default();
                    for (k, src) in scripts.iter().enumerate().filter(|(k, _)| k % 2 == w) {
                        run_forms(src, registry, RANDOM_FRAMES, 1000 + k as u64, &mut tally);
                    }
                    tally
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap()).collect()
    });
    let mut tally = Tally::default();
    for t in tallies {
        tally.add(t);
    }
    tally.assert_clean("random scripts");
    assert_eq!(
        tally.compiled, tally.scripts,
        "every script of the subset is compiled"
    );
    assert!(tally.scripts >= RANDOM_SCRIPTS, "{tally:?}");
    // The generator must exercise both outcomes, or the comparison proves little.
    assert!(tally.failures > tally.frames / 100, "{tally:?}");
    assert!(tally.failures < tally.frames / 2, "{tally:?}");
}

// ------------------------------------------------------------ behaviour

#[test]
fn after_an_error_the_compiled_program_evaluates_normally_again() {
    let registry = common::registry();
    let mut p = common::compile_rhai(
        "fn reward(obs) { #{ q: 10 / (obs.lane - 1), big: obs.lane * 4611686018427387904, s: obs.speed } }",
    )
    .unwrap();
    assert_eq!(
        p.runtime_name(),
        "rhai (compiled wasm)",
        "{:?}",
        p.not_compiled()
    );
    assert_eq!(p.not_compiled(), None);
    let lane = registry.index_of("lane").unwrap();
    let mut f = common::frame(&registry);
    for (l, ok) in [
        (1.0, false),
        (0.0, true),
        (2.0, false),
        (3.0, false),
        (0.0, true),
    ] {
        f.set(lane, l);
        let r = p.evaluate(&f);
        assert_eq!(r.is_ok(), ok, "lane {l}: {r:?}");
        if let Err(e) = r {
            assert_eq!(e.kind, ogr_sandbox::EvalErrorKind::Arithmetic, "{e}");
            assert!(e.component.is_some(), "{e}");
        } else {
            assert_eq!(p.values(), [-10.0, 0.0, 10.0]);
        }
    }
}

#[test]
fn scripts_outside_the_subset_say_why_they_are_not_compiled() {
    for (src, why) in [
        (
            "fn reward(obs) { let s = 0.0; let i = 0; while i < 3 { s += obs.speed; i += 1; } #{ a: s } }",
            "not in lowered form: a `while` loop at 1:42",
        ),
        (
            "fn reward(obs) { let label = \"fast\"; #{ a: label.len() * 1.0 } }",
            "not in lowered form: a string at 1:30",
        ),
    ] {
        let mut p = common::compile_rhai(src).unwrap();
        assert_ne!(p.runtime_name(), "rhai (compiled wasm)");
        let reason = p
            .not_compiled()
            .unwrap_or_else(|| panic!("{src} was compiled"));
        assert!(reason.contains(why), "{src}: {reason}");
        // It still runs, on the interpreter.
        p.evaluate(&common::frame(&common::registry())).unwrap();
    }
    // WebAssembly modules need no compiling.
    let wat = common::compile_wat(
        "(module (import \"reward\" \"a\" (func $a (param f64))) (func (export \"reward\") (call $a (f64.const 1))))",
    )
    .unwrap();
    assert_eq!((wat.runtime_name(), wat.not_compiled()), ("wasm", None));
}

#[test]
fn forcing_a_slower_form_steps_down_and_keeps_the_answers() {
    let registry = common::registry();
    let src = "fn reward(obs) { #{ a: exp(-obs.gap / 10.0), b: obs.lane * 2 } }";
    let mut p = common::compile_rhai(src).unwrap();
    let f = common::frame(&registry);
    let compiled = p.evaluate(&f).unwrap();
    assert_eq!(p.runtime_name(), "rhai (compiled wasm)");
    p.force_lowered();
    assert_eq!(p.runtime_name(), "rhai (lowered)");
    assert!(p.not_compiled().is_some());
    assert_eq!(p.evaluate(&f).unwrap().to_bits(), compiled.to_bits());
    p.force_interpreter();
    assert_eq!(p.runtime_name(), "rhai (straight line)");
    assert_eq!(p.evaluate(&f).unwrap().to_bits(), compiled.to_bits());
    assert_eq!(p.components(), ["a", "b"]);
}
