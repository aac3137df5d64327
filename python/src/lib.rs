//! `ogr_rs._native`: the Rust side of the Python package `ogr_rs` (python/ogr_rs).
//!
//! Thin bindings over the library crates: `sandbox` (registries, reward scripts,
//! `check`, evaluation, audit), `env` (the driving scenarios as environments, engine's
//! `DrivingEnv`) and `policy` (a trained run's policy). The Python modules give them
//! their Pythonic shape (dataclasses, gymnasium spaces); errors are raised as the
//! exception classes of `ogr_rs.errors`, built in `errors`.

use pyo3::prelude::*;

mod env;
mod errors;
mod policy;
mod sandbox;

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<sandbox::Registry>()?;
    m.add_class::<sandbox::Source>()?;
    m.add_class::<sandbox::Reward>()?;
    m.add_function(wrap_pyfunction!(sandbox::check, m)?)?;
    m.add_function(wrap_pyfunction!(sandbox::request_reviews, m)?)?;
    m.add_class::<env::NativeEnv>()?;
    m.add_class::<env::NativeVecEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add("EXPERT_REWARD", ogr_engine::baselines::EXPERT_REWARD)?;
    m.add(
        "EXPERT_REWARD_CASES",
        ogr_engine::baselines::EXPERT_REWARD_CASES,
    )?;
    Ok(())
}
