//! Every shipped example reward: lowered and interpreted Rhai agree bit for bit on
//! random frames of the shipped registry, the WebAssembly example runs, and every
//! example meant to train with passes the product's own outcome-ordering audit.

use ogr_sandbox::{
    Frame, FrameBuilder, Limits, Registry, RewardProgram, ScriptSource, VarIndex, VarType,
};

fn registry() -> Registry {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/observation_registry.toml");
    Registry::load(path.as_ref(), &ogr_engine::glue::sim_catalogue())
        .expect("the shipped registry is valid")
}

fn examples(ext: &str) -> Vec<std::path::PathBuf> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/rewards");
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    out.sort();
    out
}

/// Frames within each variable's range, with its edges and signed zeros mixed in.
fn frames(registry: &Registry, n: usize) -> Vec<Frame> {
    let mut state: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut builder = FrameBuilder::new(registry).unwrap();
    (0..n)
        .map(|_| {
            let mut f = Frame::defaults(registry);
            for (i, v) in registry.variables().iter().enumerate() {
                let (lo, hi) = v.range.unwrap_or((0.0, 1.0));
                let u = (next() % 10_001) as f64 / 10_000.0;
                let x = match (v.ty, next() % 8) {
                    (VarType::Bool, _) => (next() % 2) as f64,
                    (VarType::Int, _) => (lo + (u * (hi - lo)).round()).clamp(lo, hi),
                    (_, 0) => lo,
                    (_, 1) => hi,
                    (_, 2) => -0.0,
                    _ => lo + u * (hi - lo),
                };
                f.set(VarIndex(i), x);
            }
            builder.compute_derived(&mut f).unwrap();
            f
        })
        .collect()
}

#[test]
fn every_example_rhai_reward_is_lowered_and_agrees_with_the_interpreter() {
    let registry = registry();
    let frames = frames(&registry, 10_000);
    let scripts: Vec<_> = examples("rhai")
        .into_iter()
        .filter(|p| !p.ends_with("needs_lateral_accel.rhai"))
        .collect();
    assert!(!scripts.is_empty());
    for path in scripts {
        let source = ScriptSource::load(&path).unwrap();
        let mut lowered = RewardProgram::compile(&source, &registry, &Limits::default()).unwrap();
        // Compiled to WebAssembly by default; this test is about the lowered trees.
        lowered.force_lowered();
        assert_eq!(
            lowered.runtime_name(),
            "rhai (lowered)",
            "{}: {:?}",
            path.display(),
            lowered.not_lowered()
        );
        let mut interpreted =
            RewardProgram::compile(&source, &registry, &Limits::default()).unwrap();
        interpreted.force_interpreter();
        for (n, f) in frames.iter().enumerate() {
            match (lowered.evaluate(f), interpreted.evaluate(f)) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a.to_bits(), b.to_bits(), "{} frame {n}", path.display());
                    assert_eq!(
                        lowered.values(),
                        interpreted.values(),
                        "{} frame {n}",
                        path.display()
                    );
                }
                (Err(a), Err(b)) => assert_eq!((a.kind, a.component), (b.kind, b.component)),
                (a, b) => panic!("{} frame {n}: {a:?} vs {b:?}", path.display()),
            }
        }
    }
}

#[test]
fn the_webassembly_example_runs_on_the_shipped_registry() {
    let registry = registry();
    for path in examples("wat") {
        let source = ScriptSource::load(&path).unwrap();
        let mut p = RewardProgram::compile(&source, &registry, &Limits::default()).unwrap();
        for f in frames(&registry, 100) {
            p.evaluate(&f).unwrap();
        }
        assert!(!p.components().is_empty());
    }
}

#[test]
fn the_webassembly_example_matches_its_rhai_original() {
    let registry = registry();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/rewards");
    let load = |name: &str| {
        let source = ScriptSource::load(format!("{dir}/{name}").as_ref()).unwrap();
        RewardProgram::compile(&source, &registry, &Limits::default()).unwrap()
    };
    let (mut rhai, mut wasm) = (load("overtaking.rhai"), load("overtaking.wat"));
    assert_eq!(rhai.components(), wasm.components());
    for (n, f) in frames(&registry, 10_000).iter().enumerate() {
        let (a, b) = (rhai.evaluate(f).unwrap(), wasm.evaluate(f).unwrap());
        for (name, (x, y)) in rhai
            .components()
            .iter()
            .zip(rhai.values().iter().zip(wasm.values()))
        {
            // Only `exp` is computed differently (a polynomial in the module).
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1.0),
                "frame {n} {name}: {x} vs {y}"
            );
        }
        assert!(
            (a - b).abs() <= 1e-11 * a.abs().max(1.0),
            "frame {n}: {a} vs {b}"
        );
    }
}

#[test]
fn every_example_reward_orders_the_outcomes_as_the_audit_requires() {
    use ogr_engine::audit::{audit, Library};
    let registry = registry();
    let target = ogr_engine::train_config::Target::parse("overtaking").unwrap();
    let library = Library::cached(&target, ogr_sim::env::Controller::Mpc).unwrap();
    let scripts: Vec<_> = [examples("rhai"), examples("wat")]
        .concat()
        .into_iter()
        // It reads a variable the registry lacks: the review-request example.
        .filter(|p| !p.ends_with("needs_lateral_accel.rhai"))
        .collect();
    assert!(scripts.len() >= 2);
    for path in scripts {
        let source = ScriptSource::load(&path).unwrap();
        let mut program = RewardProgram::compile(&source, &registry, &Limits::default()).unwrap();
        let report = audit(&mut program, &registry, &library).unwrap();
        assert!(
            report.ordered(),
            "{}:\n{}",
            path.display(),
            report.markdown()
        );
    }
}
