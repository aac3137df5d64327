//! A small registry for the sandbox's own tests (the shipped one needs the simulator's catalogue).
#![allow(dead_code)]

pub mod differential;
pub mod grammar;
pub mod wasm_fuzz;

use ogr_sandbox::{
    Frame, Limits, Registry, RewardProgram, ScriptSource, SignalCatalogue, SignalInfo, VarType,
};

pub const REGISTRY: &str = r#"
[[variable]]
name = "speed"
type = "float"
unit = "m/s"
range = [0.0, 40.0]
description = "Ego speed."
default = 10.0
source = "speed"

[[variable]]
name = "limit"
type = "float"
unit = "m/s"
range = [0.0, 40.0]
description = "Speed limit."
default = 25.0
source = "limit"

[[variable]]
name = "gap"
type = "float"
unit = "m"
range = [0.0, 200.0]
description = "Gap ahead."
default = 50.0
source = "gap"

[[variable]]
name = "lane"
type = "int"
unit = "-"
range = [0, 3]
description = "Lane index."
default = 1
source = "lane"

[[variable]]
name = "collision"
type = "bool"
unit = "-"
description = "Collided this step."
default = false
source = "collision"

[[variable]]
name = "ratio"
type = "float"
unit = "1"
range = [0.0, 4.0]
description = "Speed over limit."
expr = "speed / max(limit, 0.1)"
"#;

pub fn catalogue() -> SignalCatalogue {
    SignalCatalogue::new(
        [
            ("speed", VarType::Float),
            ("limit", VarType::Float),
            ("gap", VarType::Float),
            ("lane", VarType::Int),
            ("collision", VarType::Bool),
            ("lateral_accel", VarType::Float),
        ]
        .into_iter()
        .map(|(n, ty)| SignalInfo::new(n, ty, "-")),
    )
}

pub fn registry() -> Registry {
    Registry::parse(REGISTRY, "test_registry.toml", &catalogue())
        .expect("the test registry is valid")
}

pub fn frame(registry: &Registry) -> Frame {
    let mut f = Frame::defaults(registry);
    let mut b = ogr_sandbox::FrameBuilder::new(registry).unwrap();
    b.compute_derived(&mut f).unwrap();
    f
}

pub fn compile_rhai(src: &str) -> Result<RewardProgram, ogr_sandbox::PrepareError> {
    RewardProgram::compile(
        &ScriptSource::rhai("test.rhai", src),
        &registry(),
        &Limits::default(),
    )
}

pub fn compile_wat(src: &str) -> Result<RewardProgram, ogr_sandbox::PrepareError> {
    RewardProgram::compile(
        &ScriptSource::wasm("test.wat", src.as_bytes()),
        &registry(),
        &Limits::default(),
    )
}

/// The shipped registry, with a catalogue built from its own `source` fields (the
/// simulator's catalogue is not a dependency of the sandbox), plus `lateral_accel`
/// for the example that asks for it.
pub fn shipped_registry() -> Registry {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut text = std::fs::read_to_string(format!("{root}/observation_registry.toml")).unwrap();
    text.push_str("\n[[variable]]\nname = \"lateral_accel\"\ntype = \"float\"\nunit = \"m/s^2\"\nrange = [-15.0, 15.0]\ndescription = \"Lateral acceleration.\"\ndefault = 0.0\nsource = \"lateral_accel\"\n");
    let table: toml::Table = text.parse().unwrap();
    let signals = table["variable"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|v| {
            let source = v.get("source")?.as_str()?;
            let ty = match v["type"].as_str()? {
                "float" => VarType::Float,
                "int" => VarType::Int,
                _ => VarType::Bool,
            };
            Some(SignalInfo::new(source, ty, v["unit"].as_str()?))
        });
    Registry::parse(
        &text,
        "observation_registry.toml",
        &SignalCatalogue::new(signals),
    )
    .unwrap()
}

/// Rhai's own answer for `src` on `frame`: the script run by a plain `rhai::Engine`
/// with its standard packages (not the sandbox's engine), `obs` an object map of the
/// frame's values typed as the registry says, `reward(obs)` called directly. The
/// components, sorted by name, or the error's text.
pub fn rhai_reference(
    src: &str,
    registry: &Registry,
    frame: &Frame,
) -> Result<Vec<(String, f64)>, String> {
    let mut engine = rhai::Engine::new();
    let limits = Limits::default();
    engine.set_max_call_levels(limits.max_call_depth);
    engine.set_max_operations(limits.max_operations);
    engine.set_max_expr_depths(limits.max_expr_depth, limits.max_fn_expr_depth);
    engine.register_fn("clamp", |x: f64, lo: f64, hi: f64| x.max(lo).min(hi));
    engine.register_fn("ceil", |x: f64| x.ceil());
    let ast = engine.compile(src).map_err(|e| e.to_string())?;
    let mut obs = rhai::Map::new();
    for (i, v) in registry.variables().iter().enumerate() {
        let x = frame.get(ogr_sandbox::VarIndex(i));
        let value = match v.ty {
            VarType::Float => rhai::Dynamic::from_float(x),
            VarType::Int => rhai::Dynamic::from_int(x as i64),
            VarType::Bool => rhai::Dynamic::from_bool(x != 0.0),
        };
        obs.insert(v.name.as_str().into(), value);
    }
    let map: rhai::Map = engine
        .call_fn(&mut rhai::Scope::new(), &ast, "reward", (obs,))
        .map_err(|e| e.to_string())?;
    map.into_iter()
        .map(|(k, v)| {
            let x = v
                .as_float()
                .or_else(|_| v.as_int().map(|i| i as f64))
                .map_err(|t| format!("component {k} is {t}"))?;
            Ok((k.to_string(), x))
        })
        .collect()
}

/// A program's components, sorted by name.
pub fn named_values(p: &RewardProgram) -> Vec<(String, f64)> {
    let mut v: Vec<(String, f64)> = p
        .components()
        .iter()
        .cloned()
        .zip(p.values().iter().copied())
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}
