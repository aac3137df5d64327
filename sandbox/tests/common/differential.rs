//! Every form of a Rhai reward on the same frames: compiled, lowered, and the two
//! interpreted plans, compared bit for bit (the interpreter is the reference).

use ogr_sandbox::{
    EvalError, Frame, FrameBuilder, Limits, Registry, RewardProgram, ScriptSource, VarIndex,
    VarType,
};

/// A small deterministic generator (xorshift), so failures reproduce.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn pick<'a, T>(&mut self, xs: &'a [T]) -> &'a T {
        &xs[self.below(xs.len())]
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() % 1_000_001) as f64 / 1_000_000.0
    }
}

/// Edge values every float variable sometimes takes, whatever its range.
const FLOAT_EDGES: [f64; 13] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e300,
    -1e300,
    1e-300,
    -1e-300,
    f64::MAX,
    f64::MIN_POSITIVE,
    f64::INFINITY,
    f64::NAN,
];

/// Edge values of int variables: beyond any range, where arithmetic overflows.
const INT_EDGES: [f64; 8] = [0.0, -1.0, 1.0, 9.0e15, -9.0e15, 1e19, -1e19, f64::NAN];

/// A frame: mostly in range (range ends and signed zeros included), sometimes edges.
pub fn random_frame(rng: &mut Rng, registry: &Registry, builder: &mut FrameBuilder) -> Frame {
    let mut f = Frame::defaults(registry);
    for (i, v) in registry.variables().iter().enumerate() {
        let (lo, hi) = v.range.unwrap_or((-10.0, 10.0));
        let x = match (v.ty, rng.below(40)) {
            (VarType::Bool, _) => rng.below(2) as f64,
            (VarType::Int, 0) => *rng.pick(&INT_EDGES),
            (VarType::Int, _) => (lo + (rng.unit() * (hi - lo)).round()).clamp(lo, hi),
            (VarType::Float, 0) => *rng.pick(&FLOAT_EDGES),
            (VarType::Float, 1..=3) => lo,
            (VarType::Float, 4..=6) => hi,
            (VarType::Float, 7..=9) => -0.0,
            (VarType::Float, _) => lo + rng.unit() * (hi - lo),
        };
        f.set(VarIndex(i), x);
    }
    // Derived variables take the value their expression gives (or keep the draw).
    let _ = builder.compute_derived(&mut f);
    f
}

/// Compares two outcomes; `strict` also compares messages and positions.
pub fn differs(
    a: &Result<f64, EvalError>,
    pa: &RewardProgram,
    b: &Result<f64, EvalError>,
    pb: &RewardProgram,
    strict: bool,
) -> Option<String> {
    match (a, b) {
        (Ok(x), Ok(y)) => {
            let bits =
                |p: &RewardProgram| p.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            if x.to_bits() != y.to_bits()
                || bits(pa) != bits(pb)
                || pa.components() != pb.components()
            {
                return Some(format!(
                    "total {x:e} vs {y:e}, components {:?} {:?} vs {:?} {:?}",
                    pa.components(),
                    pa.values(),
                    pb.components(),
                    pb.values()
                ));
            }
            None
        }
        (Err(x), Err(y)) => {
            let same = (x.kind, &x.component) == (y.kind, &y.component)
                && (!strict || (x.pos, &x.message) == (y.pos, &y.message));
            (!same).then(|| format!("{x} vs {y}"))
        }
        (x, y) => Some(format!("{x:?} vs {y:?}")),
    }
}

/// The call plan against the reference plan: the same outcome (both fail or both
/// succeed) and, on success, the same value for every component name. (The call plan
/// evaluates the whole map before checking it and sums it in key order, so its error
/// classes and the last bits of its total may legitimately differ from the
/// straight-line plan's.)
fn call_plan_differs(
    a: &Result<f64, EvalError>,
    pa: &RewardProgram,
    b: &Result<f64, EvalError>,
    pb: &RewardProgram,
) -> Option<String> {
    match (a, b) {
        (Ok(_), Ok(_)) => {
            for (name, v) in pa.components().iter().zip(pa.values()) {
                let other = pb
                    .components()
                    .iter()
                    .position(|c| c == name)
                    .map(|k| pb.values()[k]);
                if other.map(f64::to_bits) != Some(v.to_bits()) && !(other.is_none() && *v == 0.0) {
                    return Some(format!("component {name}: {v:e} vs {other:?}"));
                }
            }
            None
        }
        (Err(_), Err(_)) => None,
        (x, y) => Some(format!("{x:?} vs {y:?}")),
    }
}

/// Mismatches between forms over many scripts and frames.
#[derive(Debug, Default)]
pub struct Tally {
    pub scripts: usize,
    pub refused: usize,
    pub compiled: usize,
    pub lowered: usize,
    pub frames: usize,
    pub failures: usize,
    pub mismatches: usize,
    pub first: Vec<String>,
}

impl Tally {
    /// Adds another tally's counts.
    pub fn add(&mut self, t: Tally) {
        self.scripts += t.scripts;
        self.refused += t.refused;
        self.compiled += t.compiled;
        self.lowered += t.lowered;
        self.frames += t.frames;
        self.failures += t.failures;
        self.mismatches += t.mismatches;
        self.first.extend(t.first);
    }

    fn mismatch(&mut self, what: String) {
        self.mismatches += 1;
        if self.first.len() < 5 {
            self.first.push(what);
        }
    }

    /// Prints the counts and fails on any mismatch, showing the first ones.
    pub fn assert_clean(&self, what: &str) {
        eprintln!(
            "{what}: {} scripts ({} refused by Rhai; {} compiled, {} lowered), {} evaluations in every form ({} failing alike), {} mismatches",
            self.scripts, self.refused, self.compiled, self.lowered, self.frames, self.failures, self.mismatches
        );
        assert_eq!(
            self.mismatches,
            0,
            "{what}: {} mismatches; first:\n{}",
            self.mismatches,
            self.first.join("\n---\n")
        );
    }
}

/// Runs `src` in every form it has on `frames` random frames and counts mismatches.
/// Returns the default program (to inspect its form), or `None` when Rhai refuses it.
pub fn run_forms(
    src: &str,
    registry: &Registry,
    frames: usize,
    seed: u64,
    tally: &mut Tally,
) -> Option<RewardProgram> {
    let source = ScriptSource::rhai("generated.rhai", src);
    let compile = || RewardProgram::compile(&source, registry, &Limits::default());
    let Ok(default) = compile() else {
        tally.refused += 1;
        return None;
    };
    let Ok(mut compiled) = compile() else {
        tally.mismatch(format!("compiled only once:\n{src}"));
        return None;
    };
    let mut lowered = compile().ok()?;
    lowered.force_lowered();
    let mut interpreted = compile().ok()?;
    interpreted.force_interpreter();
    let mut call = compile().ok()?;
    call.force_call_plan();
    let is_compiled = compiled.runtime_name() == "rhai (compiled wasm)";
    let is_lowered = lowered.runtime_name() == "rhai (lowered)";
    tally.scripts += 1;
    tally.compiled += usize::from(is_compiled);
    tally.lowered += usize::from(is_lowered);
    let mut builder = FrameBuilder::new(registry).ok()?;
    let mut rng = Rng(seed | 1);
    for n in 0..frames {
        let f = random_frame(&mut rng, registry, &mut builder);
        let i = interpreted.evaluate(&f);
        let k = call.evaluate(&f);
        tally.frames += 1;
        tally.failures += usize::from(i.is_err());
        let mut problems = vec![call_plan_differs(&i, &interpreted, &k, &call)
            .map(|d| format!("call plan vs {}: {d}", interpreted.runtime_name()))];
        if is_lowered {
            let l = lowered.evaluate(&f);
            problems.push(
                differs(&l, &lowered, &i, &interpreted, false)
                    .map(|d| format!("lowered vs interpreter: {d}")),
            );
            if is_compiled {
                let c = compiled.evaluate(&f);
                problems.push(
                    differs(&c, &compiled, &l, &lowered, true)
                        .map(|d| format!("compiled vs lowered: {d}")),
                );
            }
        }
        for p in problems.into_iter().flatten() {
            tally.mismatch(format!("frame {n} {:?}: {p}\n{src}", f.values()));
        }
    }
    Some(default)
}
