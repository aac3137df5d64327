//! A small registry for the sandbox's own tests (the shipped one needs the simulator's catalogue).
#![allow(dead_code)]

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
        .map(|(n, ty)| SignalInfo {
            name: n.into(),
            ty,
            unit: "-".into(),
        }),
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
