//! The registry tells the generators what the simulator measures, word for word in
//! their prompts: every variable with a `source` must agree with its signal — type,
//! unit, range, default and description — and a registry that contradicts the
//! simulator is refused with the line of the contradiction.

use crate::glue::{sim_catalogue, EMBEDDED_REGISTRY};
use ogr_sandbox::registry::Derivation;
use ogr_sandbox::{Registry, VarType};

/// A description as the registry words it for a Rhai author: a boolean signal's
/// "1 when …" is a variable that is `true` when it holds.
fn as_registry_words(signal: &ogr_sim::SignalSpec) -> String {
    let d = signal.description;
    if signal.kind == ogr_sim::SignalKind::Bool {
        for lead in ["when", "while"] {
            if let Some(rest) = d.strip_prefix(&format!("1 {lead}")) {
                return format!("True {lead}{rest}");
            }
        }
    }
    d.to_string()
}

#[test]
fn every_shipped_variable_agrees_with_its_signal() {
    let registry = Registry::parse(
        EMBEDDED_REGISTRY,
        "observation_registry.toml",
        &sim_catalogue(),
    )
    .expect("the shipped registry loads");
    let mut checked = 0;
    for v in registry.variables() {
        let Derivation::Source { signal, .. } = &v.derivation else {
            continue;
        };
        let spec = ogr_sim::Signal::from_name(signal)
            .expect("a source names a signal")
            .spec();
        let case = format!("variable `{}` (line {})", v.name, v.line);
        assert_eq!(
            v.description,
            as_registry_words(spec),
            "{case}: description"
        );
        let unit = |u: &str| {
            if u == "-" || u == "1" {
                String::new()
            } else {
                u.to_string()
            }
        };
        assert_eq!(unit(&v.unit), unit(spec.unit), "{case}: unit");
        let kind = match spec.kind {
            ogr_sim::SignalKind::Float => VarType::Float,
            ogr_sim::SignalKind::Int => VarType::Int,
            ogr_sim::SignalKind::Bool => VarType::Bool,
        };
        assert_eq!(v.ty, kind, "{case}: type");
        if let (Some(r), Some([lo, hi])) = (v.range, spec.range) {
            if v.ty != VarType::Bool {
                assert_eq!(r, (lo, hi), "{case}: range");
            }
        }
        if let Some(none) = spec.none {
            assert_eq!(v.default, Some(none), "{case}: default");
        }
        if let (Some(d), Some((lo, hi))) = (v.default, v.range) {
            assert!((lo..=hi).contains(&d), "{case}: default in range");
        }
        checked += 1;
    }
    assert!(checked >= 30, "{checked} source variables checked");
}

/// Every way a variable can contradict its signal is an error at its own line, all of
/// them in one pass; a source variable without a description, unit, range or default
/// takes the signal's.
#[test]
fn a_registry_that_contradicts_the_simulator_is_refused_at_the_line() {
    let text = r#"[[variable]]
name = "front_gap"
type = "float"
unit = "m"
range = [0.0, 200.0]
description = "Gap ahead (capped when there is none)."
default = 200.0
source = "front_gap"

[[variable]]
name = "min_ttc"
type = "float"
unit = "ms"
range = [0.0, 10.0]
description = "Smallest time to collision."
default = 10.0
source = "min_ttc"

[[variable]]
name = "lane"
type = "float"
unit = "-"
range = [0, 3]
description = "Lane."
source = "lane_index"

[[variable]]
name = "gap_behind"
type = "float"
source = "rear_gap"
"#;
    let errors = Registry::parse(text, "r.toml", &sim_catalogue())
        .expect_err("the registry contradicts the simulator")
        .0;
    let at = |line: u32, field: &str| {
        errors
            .iter()
            .find(|e| e.line == line && e.field == field)
            .unwrap_or_else(|| panic!("no {field} error at line {line}: {errors:#?}"))
    };
    assert!(at(5, "range").message.contains("[0, 100]"), "{errors:#?}");
    assert!(at(7, "default").message.contains("100"), "{errors:#?}");
    assert!(at(13, "unit").message.contains("`s`"), "{errors:#?}");
    assert!(at(21, "type").message.contains("int"), "{errors:#?}");
    assert_eq!(errors.len(), 4, "{errors:#?}");
    // Left out, the facts come from the signal.
    let ok = "[[variable]]\nname = \"gap_behind\"\ntype = \"float\"\nsource = \"rear_gap\"\n";
    let r = Registry::parse(ok, "r.toml", &sim_catalogue()).expect("loads");
    let v = &r.variables()[0];
    assert_eq!(v.range, Some((0.0, 100.0)));
    assert_eq!(v.default, Some(100.0));
    assert_eq!(v.unit, "m");
    assert!(v.description.contains("100 when none"), "{}", v.description);
}
