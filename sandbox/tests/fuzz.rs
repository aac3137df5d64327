//! Arbitrary source text never panics the compiler or the evaluator.

mod common;
use proptest::prelude::*;

/// Fragments of reward-like Rhai, so random text often parses and reaches evaluation.
fn fragment() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("obs.speed".to_string()),
        Just("obs.lane".to_string()),
        Just("obs.collision".to_string()),
        Just("obs.nope".to_string()),
        Just("obs".to_string()),
        Just("1.0".to_string()),
        Just("0".to_string()),
        Just("9223372036854775807".to_string()),
        Just("-".to_string()),
        Just("/".to_string()),
        Just("*".to_string()),
        Just("+".to_string()),
        Just("(".to_string()),
        Just(")".to_string()),
        Just("if".to_string()),
        Just("else".to_string()),
        Just("{".to_string()),
        Just("}".to_string()),
        Just("#{ a: ".to_string()),
        Just("loop".to_string()),
        Just("return".to_string()),
        Just("let x = ".to_string()),
        Just(";".to_string()),
        Just("clamp(".to_string()),
        Just(",".to_string()),
        Just("\"s\"".to_string()),
        "[a-z_]{1,6}",
        "\\PC{0,4}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(src in "\\PC{0,200}") {
        if let Ok(mut p) = common::compile_rhai(&src) {
            let _ = p.evaluate(&common::frame(&common::registry()));
        }
    }

    #[test]
    fn reward_shaped_noise_never_panics(body in proptest::collection::vec(fragment(), 0..40)) {
        let src = format!("fn reward(obs) {{ {} }}", body.join(" "));
        if let Ok(mut p) = common::compile_rhai(&src) {
            let _ = p.evaluate(&common::frame(&common::registry()));
        }
    }

    #[test]
    fn arbitrary_bytes_as_wasm_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let mut with_magic = b"\0asm\x01\0\0\0".to_vec();
        with_magic.extend_from_slice(&bytes);
        for b in [bytes, with_magic] {
            let source = ogr_sandbox::ScriptSource::wasm("fuzz.wasm", b);
            let _ = ogr_sandbox::RewardProgram::compile(&source, &common::registry(), &ogr_sandbox::Limits::default());
        }
    }
}
