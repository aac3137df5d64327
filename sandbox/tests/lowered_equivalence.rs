//! The lowered form gives the interpreter's answers: same components bit for bit,
//! same error classes, over random frames with edge values.

mod common;
use ogr_sandbox::{Frame, Registry};

/// A small deterministic generator (xorshift), so failures reproduce.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn float(&mut self) -> f64 {
        const EDGES: [f64; 9] = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            1e300,
            -1e300,
            1e-300,
            f64::MAX,
            f64::MIN_POSITIVE,
        ];
        match self.next() % 4 {
            0 => EDGES[(self.next() % EDGES.len() as u64) as usize],
            _ => (self.next() % 20_000) as f64 / 100.0 - 100.0,
        }
    }
}

fn random_frame(rng: &mut Rng, registry: &Registry) -> Frame {
    let mut f = Frame::defaults(registry);
    for (i, v) in registry.variables().iter().enumerate() {
        let x = match v.ty {
            ogr_sandbox::VarType::Float => rng.float(),
            ogr_sandbox::VarType::Int => {
                [0.0, 1.0, 2.0, 3.0, -1.0, 9.0e15][(rng.next() % 6) as usize]
            }
            ogr_sandbox::VarType::Bool => (rng.next() % 2) as f64,
        };
        f.set(ogr_sandbox::VarIndex(i), x);
    }
    f
}

fn assert_equivalent(src: &str, frames: usize) {
    let registry = common::registry();
    let mut lowered = common::compile_rhai(src).unwrap();
    // Compiled to WebAssembly by default; this file tests the lowered trees themselves.
    lowered.force_lowered();
    assert_eq!(
        lowered.runtime_name(),
        "rhai (lowered)",
        "{src}: {:?}",
        lowered.not_lowered()
    );
    let mut interpreted = common::compile_rhai(src).unwrap();
    interpreted.force_interpreter();
    assert_eq!(interpreted.runtime_name(), "rhai (straight line)");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for n in 0..frames {
        let mut f = random_frame(&mut rng, &registry);
        // `ratio` is derived; keep it consistent with its sources.
        ogr_sandbox::FrameBuilder::new(&registry)
            .unwrap()
            .compute_derived(&mut f)
            .unwrap();
        match (lowered.evaluate(&f), interpreted.evaluate(&f)) {
            (Ok(a), Ok(b)) => {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "frame {n}: total {a} vs {b} for {:?}",
                    f.values()
                );
                for (x, y) in lowered.values().iter().zip(interpreted.values()) {
                    assert_eq!(x.to_bits(), y.to_bits(), "frame {n}: {:?}", f.values());
                }
            }
            (Err(a), Err(b)) => {
                assert_eq!(
                    (a.kind, &a.component),
                    (b.kind, &b.component),
                    "frame {n}: {a} vs {b}"
                );
            }
            (a, b) => panic!(
                "frame {n}: lowered {a:?} vs interpreted {b:?} on {:?}",
                f.values()
            ),
        }
    }
}

#[test]
fn a_realistic_reward_is_lowered_and_agrees() {
    assert_equivalent(
        "fn headway(obs, k) {\n let t = obs.gap / max(obs.speed, 1.0);\n if t < k { -(k - t) * 0.5 } else { 0.0 }\n}\n\
         fn reward(obs) {\n let r = obs.ratio;\n let speed = if r <= 1.0 { r } else { 1.0 - 3.0 * (r - 1.0) };\n\
          #{ speed: 0.5 * speed, headway: headway(obs, 2.0), safety: if obs.collision { -20.0 } else { -exp(-clamp(obs.gap, 0.0, 10.0) / 1.5) },\n\
             lane: -0.2 * min(abs(obs.lane - 1), 2), time: -0.01, mixed: obs.lane * 0.5 + obs.speed % 7.0 }\n}",
        3000,
    );
}

#[test]
fn integer_faults_agree() {
    assert_equivalent("fn reward(obs) { let d = obs.lane - 1; #{ q: 10 / d, r: 7 % d, big: obs.lane * 4611686018427387904, n: -(obs.lane - 9223372036854775807 - 1) } }", 500);
}

#[test]
fn comparisons_logic_and_nan_agree() {
    assert_equivalent(
        "fn reward(obs) { let x = obs.speed - obs.limit; let fast = x > 0.0 && !obs.collision || obs.lane == 3;\n\
         #{ a: if fast { max(x, 0.0) } else { min(x, -1.0) }, b: if obs.collision == (obs.lane >= 2) { 1 } else { 2 }, c: sqrt(x), d: floor(x) + ceil(x) + round(x) + ln(abs(x) + 1.0), e: powf(abs(x), 0.5) } }",
        3000,
    );
}

#[test]
fn unsupported_shapes_fall_back_to_the_interpreter_with_a_reason() {
    for (src, why) in [
        (
            "fn reward(obs) { let s = 0.0; while s < 3.0 { s += obs.speed; } #{ a: s } }",
            "a `while` loop",
        ),
        (
            "fn reward(obs) { let b = if obs.collision { 1.0 } else { false }; #{ a: 1.0 } }",
            "different types",
        ),
        (
            "fn reward(obs) { let b = if obs.collision { 1.0 } else { 1 }; #{ a: b / b } }",
            "an int on some paths and a float on others",
        ),
        (
            "fn reward(obs) { #{ a: sqrt(obs.lane) } }",
            "outside the lowered subset",
        ),
        (
            "fn reward(obs) { let x = if obs.collision { return #{ a: 1.0 }; } else { 2.0 }; #{ a: x } }",
            "early `return` inside an expression",
        ),
    ] {
        let p = common::compile_rhai(src).unwrap();
        let reason = p
            .not_lowered()
            .unwrap_or_else(|| panic!("{src} was lowered"));
        assert!(reason.contains(why), "{src}: {reason}");
    }
}

#[test]
fn derived_registry_variables_are_lowered_and_agree() {
    let text = format!(
        "{}\n[[variable]]\nname = \"fast\"\ntype = \"bool\"\nunit = \"-\"\ndescription = \"f\"\nexpr = \"ratio > 1.0 && !collision\"\n\n[[variable]]\nname = \"lanes_left\"\ntype = \"int\"\nunit = \"-\"\nrange = [-10, 10]\ndescription = \"l\"\nexpr = \"if fast {{ 3 - lane }} else {{ lane * 2 }}\"\n",
        common::REGISTRY
    );
    let registry = Registry::parse(&text, "r.toml", &common::catalogue()).unwrap();
    let mut lowered = ogr_sandbox::FrameBuilder::new(&registry).unwrap();
    assert!(lowered.is_lowered());
    let mut interpreted = ogr_sandbox::FrameBuilder::new(&registry).unwrap();
    interpreted.force_interpreter();
    assert!(!interpreted.is_lowered());
    let mut rng = Rng(7);
    for n in 0..3000 {
        let signals: Vec<f64> = (0..6)
            .map(|k| {
                if k == 3 {
                    (rng.next() % 4) as f64
                } else if k == 4 {
                    (rng.next() % 2) as f64
                } else {
                    rng.float()
                }
            })
            .collect();
        let (mut a, mut b) = (Frame::defaults(&registry), Frame::defaults(&registry));
        match (
            lowered.fill(&signals, &mut a),
            interpreted.fill(&signals, &mut b),
        ) {
            (Ok(()), Ok(())) => {
                let bits = |f: &Frame| f.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "frame {n}: {signals:?}");
            }
            (Err(x), Err(y)) => assert_eq!(x.kind, y.kind),
            (x, y) => panic!("frame {n}: {x:?} vs {y:?} on {signals:?}"),
        }
    }
}
