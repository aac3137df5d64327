//! Registry validation: one test per error, each naming file, line and field.

mod common;
use ogr_sandbox::{Registry, RegistryError};

fn errors(text: &str) -> Vec<RegistryError> {
    match Registry::parse(text, "reg.toml", &common::catalogue()) {
        Ok(_) => panic!("expected the registry to be rejected"),
        Err(e) => e.0,
    }
}

const SPEED: &str = "[[variable]]\nname = \"speed\"\ntype = \"float\"\nunit = \"m/s\"\nrange = [0.0, 40.0]\ndescription = \"Ego speed.\"\nsource = \"speed\"\n";

#[test]
fn a_valid_registry_loads_with_typed_variables_in_order() {
    let r = common::registry();
    assert_eq!(r.len(), 6);
    assert_eq!(r.index_of("gap").unwrap().0, 2);
    assert_eq!(r.by_name("lane").unwrap().ty, ogr_sandbox::VarType::Int);
    assert_eq!(r.by_name("collision").unwrap().range, None);
}

#[test]
fn duplicate_names_are_rejected_with_both_lines() {
    let e = errors(&format!("{SPEED}\n{SPEED}"));
    assert_eq!(e.len(), 1);
    assert_eq!((e[0].line, e[0].field.as_str()), (10, "name"));
    assert!(
        e[0].message.contains("already defined at line 1"),
        "{}",
        e[0].message
    );
    assert_eq!(e[0].to_string(), "reg.toml:10: variable `speed`, field `name`: duplicate: `speed` is already defined at line 1");
}

#[test]
fn unknown_type_is_rejected() {
    let e = errors(&SPEED.replace("\"float\"", "\"double\""));
    assert_eq!((e[0].line, e[0].field.as_str()), (3, "type"));
    assert!(e[0].message.contains("unknown type `double`"));
}

#[test]
fn unknown_source_signal_is_rejected() {
    let e = errors(&SPEED.replace("source = \"speed\"", "source = \"sped\""));
    assert_eq!((e[0].line, e[0].field.as_str()), (7, "source"));
    assert!(e[0].message.contains("unknown source signal `sped`"));
}

#[test]
fn expr_reading_an_unknown_variable_is_rejected() {
    let text = format!("{SPEED}\n[[variable]]\nname = \"x\"\ntype = \"float\"\nunit = \"1\"\nrange = [0.0, 1.0]\ndescription = \"x\"\nexpr = \"speed / nope\"\n");
    let e = errors(&text);
    assert_eq!((e[0].line, e[0].field.as_str()), (15, "expr"));
    assert!(
        e[0].message
            .contains("`nope`, which the registry does not define"),
        "{}",
        e[0].message
    );
}

#[test]
fn expr_reading_a_later_variable_is_rejected() {
    let text = format!("[[variable]]\nname = \"x\"\ntype = \"float\"\nunit = \"1\"\nrange = [0.0, 1.0]\ndescription = \"x\"\nexpr = \"speed * 2.0\"\n\n{SPEED}");
    let e = errors(&text);
    assert_eq!((e[0].line, e[0].field.as_str()), (7, "expr"));
    assert!(
        e[0].message.contains("defined later (line 10)"),
        "{}",
        e[0].message
    );
}

#[test]
fn expr_that_does_not_compile_is_rejected() {
    let text = format!("{SPEED}\n[[variable]]\nname = \"x\"\ntype = \"float\"\nunit = \"1\"\nrange = [0.0, 1.0]\ndescription = \"x\"\nexpr = \"speed * (\"\n");
    let e = errors(&text);
    assert_eq!((e[0].line, e[0].field.as_str()), (15, "expr"));
    assert!(e[0].message.starts_with("does not compile"));
}

#[test]
fn range_with_min_above_max_is_rejected() {
    let e = errors(&SPEED.replace("[0.0, 40.0]", "[40.0, 0.0]"));
    assert_eq!((e[0].line, e[0].field.as_str()), (5, "range"));
    assert!(e[0].message.contains("min 40 is greater than max 0"));
}

#[test]
fn default_outside_the_range_is_rejected() {
    let e = errors(&SPEED.replace("source =", "default = 99.0\nsource ="));
    assert_eq!((e[0].line, e[0].field.as_str()), (7, "default"));
    assert!(e[0].message.contains("outside the range [0, 40]"));
}

#[test]
fn both_source_and_expr_or_neither_are_rejected() {
    let both = errors(&SPEED.replace("source =", "expr = \"1.0\"\nsource ="));
    assert!(both[0].message.contains("exactly one"));
    let neither = errors(&SPEED.replace("source = \"speed\"\n", ""));
    assert!(neither[0].message.contains("exactly one"));
}

#[test]
fn every_problem_is_reported_in_one_pass() {
    let text = format!(
        "{}\n{}\n[[variable]]\nname = \"bad name\"\ntype = \"int\"\nunit = \"-\"\nrange = [0.5, 2]\ndescription = \"\"\nsource = \"speed\"\n",
        SPEED.replace("\"float\"", "\"real\""),
        SPEED.replace("[0.0, 40.0]", "[1.0, 0.0]").replace("\"speed\"\ntype", "\"speed2\"\ntype")
    );
    let e = errors(&text);
    let fields: Vec<&str> = e.iter().map(|e| e.field.as_str()).collect();
    assert_eq!(
        fields,
        ["type", "range", "name", "description", "range"],
        "{e:#?}"
    );
}

#[test]
fn malformed_toml_names_the_line() {
    let e = errors("[[variable]]\nname = \"speed\"\ntype = \n");
    assert_eq!(e[0].line, 3);
    assert!(e[0].message.starts_with("not valid registry TOML"));
    // A problem of the file as a whole names no field.
    let shown = e[0].to_string();
    assert!(
        shown.starts_with("reg.toml:3: not valid registry TOML"),
        "{shown}"
    );
}

#[test]
fn a_missing_file_is_an_error_not_a_panic() {
    let e = Registry::load(
        std::path::Path::new("/nonexistent/registry.toml"),
        &common::catalogue(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("cannot read the registry"));
}

#[test]
fn derived_variables_are_computed_from_sources_by_index() {
    let r = common::registry();
    let mut b = ogr_sandbox::FrameBuilder::new(&r).unwrap();
    let mut f = ogr_sandbox::Frame::defaults(&r);
    // catalogue order: speed, limit, gap, lane, collision, lateral_accel
    b.fill(&[20.0, 25.0, 30.0, 2.0, 1.0, 0.3], &mut f).unwrap();
    assert_eq!(f.values(), [20.0, 25.0, 30.0, 2.0, 1.0, 0.8]);
}

#[test]
fn a_registry_retains_only_what_a_host_can_fill() {
    let r = common::registry();
    // A host without `limit`: `limit` goes, and so does `ratio`, which reads it.
    let (kept, dropped) = r.retain_sources(|s| s != "limit");
    assert_eq!(dropped, ["limit", "ratio"]);
    let names: Vec<&str> = kept.variables().iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["speed", "gap", "lane", "collision"]);
    let mut b = ogr_sandbox::FrameBuilder::new(&kept).unwrap();
    let mut f = ogr_sandbox::Frame::defaults(&kept);
    b.fill(&[20.0, 25.0, 30.0, 2.0, 1.0, 0.3], &mut f).unwrap();
    assert_eq!(f.values(), [20.0, 30.0, 2.0, 1.0]);

    // Dropping a source after the derived one's reads renumbers them correctly.
    let (kept, dropped) = r.retain_sources(|s| s != "gap");
    assert_eq!(dropped, ["gap"]);
    let mut b = ogr_sandbox::FrameBuilder::new(&kept).unwrap();
    let mut f = ogr_sandbox::Frame::defaults(&kept);
    b.fill(&[20.0, 25.0, 30.0, 2.0, 1.0, 0.3], &mut f).unwrap();
    assert_eq!(f.values(), [20.0, 25.0, 2.0, 1.0, 0.8]);
    assert_eq!(r.retain_sources(|_| true).0, r);
}
