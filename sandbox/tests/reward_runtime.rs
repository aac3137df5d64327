//! The Rhai runtime's behaviour: reads, components, both evaluation plans, types.

mod common;
use ogr_sandbox::{check, Limits, ScriptSource};

#[test]
fn reads_are_listed_from_every_branch_and_helper_in_source_order() {
    let src = "fn h(obs) { obs.gap } fn reward(obs) { let x = if obs.collision { obs.lane } else { 0 }; #{ a: h(obs) + obs.speed, b: x } }";
    let c = check(
        &ScriptSource::rhai("t.rhai", src),
        &common::registry(),
        &Limits::default(),
    )
    .unwrap();
    let names: Vec<&str> = c.reads.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["gap", "collision", "lane", "speed"]);
    assert!(c.missing.is_empty());
}

#[test]
fn straight_line_and_call_plans_agree() {
    let r = common::registry();
    let straight = "fn h(obs, k) { clamp(obs.gap / k, 0.0, 1.0) }\nfn reward(obs) {\n let r = obs.ratio;\n #{ speed: if r > 1.0 { 2.0 - r } else { r }, headway: h(obs, 30.0), lane: obs.lane, crash: if obs.collision { -10.0 } else { 0.0 } }\n}";
    // The same reward with an early return: forces the call plan.
    let call = straight.replace(
        "fn reward(obs) {\n",
        "fn reward(obs) {\n if obs.speed < -1.0 { return #{}; }\n",
    );
    let mut a = common::compile_rhai(straight).unwrap();
    let mut b = common::compile_rhai(&call).unwrap();
    // Early returns compile too now; this test is about the interpreter's two plans.
    b.force_interpreter();
    assert_eq!(a.runtime_name(), "rhai (compiled wasm)");
    assert_eq!(b.runtime_name(), "rhai (call)");
    let mut f = common::frame(&r);
    let mut builder = ogr_sandbox::FrameBuilder::new(&r).unwrap();
    for (speed, gap, lane, crash) in [
        (0.0, 0.0, 0, 0.0),
        (10.0, 15.0, 1, 0.0),
        (30.0, 45.0, 3, 1.0),
        (40.0, 200.0, 2, 0.0),
    ] {
        builder
            .fill(&[speed, 25.0, gap, lane as f64, crash, 0.0], &mut f)
            .unwrap();
        let (ta, tb) = (a.evaluate(&f).unwrap(), b.evaluate(&f).unwrap());
        assert_eq!(ta.to_bits(), tb.to_bits());
        // The call plan reads keys in map (sorted) order; compare by name.
        for (name, v) in a.components().iter().zip(a.values()) {
            let k = b.components().iter().position(|c| c == name).unwrap();
            assert_eq!(v.to_bits(), b.values()[k].to_bits(), "{name}");
        }
    }
}

#[test]
fn variables_have_their_registry_types_in_scripts() {
    let mut p = common::compile_rhai("fn reward(obs) { #{ half_lane: obs.lane / 2, crash: if obs.collision { 1.0 } else { 0.0 } } }").unwrap();
    let r = common::registry();
    let mut f = common::frame(&r);
    f.set(r.index_of("lane").unwrap(), 3.0);
    f.set(r.index_of("collision").unwrap(), 1.0);
    p.evaluate(&f).unwrap();
    // `lane` is an int (3 / 2 == 1) and `collision` a bool (usable as a condition).
    assert_eq!(p.components(), ["half_lane", "crash"]);
    assert_eq!(p.values(), [1.0, 1.0]);
}

#[test]
fn a_frame_builder_reports_a_failing_derived_expression_by_name() {
    let text = format!("{}\n[[variable]]\nname = \"bad\"\ntype = \"int\"\nunit = \"-\"\nrange = [0, 10]\ndescription = \"b\"\nexpr = \"lane / (lane - lane)\"\n", common::REGISTRY);
    let r = ogr_sandbox::Registry::parse(&text, "r.toml", &common::catalogue()).unwrap();
    let mut b = ogr_sandbox::FrameBuilder::new(&r).unwrap();
    let mut f = ogr_sandbox::Frame::defaults(&r);
    let e = b.fill(&[1.0, 1.0, 1.0, 1.0, 0.0, 0.0], &mut f).unwrap_err();
    assert_eq!(e.kind, ogr_sandbox::EvalErrorKind::Arithmetic);
    assert!(e.to_string().contains("registry variable bad"), "{e}");
}
