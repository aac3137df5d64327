//! Rewards checked on the reference episodes' frames (`Library::trial`): the shipped
//! rewards cost far less than the budget, a sane reward that fails only on an
//! impossible default is accepted with a warning, one that fails on a real frame is
//! refused naming it, and the costliest reward the budget admits audits in bounded
//! time. Figures: `cargo test -p ogr-engine --lib reward_trial -- --nocapture`.

use super::fixtures::registry;
use crate::audit::{audit, Library};
use crate::baselines::EXPERT_REWARD;
use crate::train_config::Target;
use ogr_agents::agents::{AcceptAll, Agents, Call};
use ogr_agents::backend::Heuristic;
use ogr_agents::context::{
    variables_of, RewardAnalystContext, RewardGeneratorContext, ScenarioInfo,
};
use ogr_agents::prompts::Prompts;
use ogr_sandbox::{
    check, check_and_compile_on, check_on, CostUnit, Limits, Registry, ScriptSource, Trial,
};
use ogr_sim::env::Controller;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

fn library() -> Arc<Library> {
    Library::cached(
        &Target::parse("overtaking").unwrap(),
        Controller::PurePursuit,
    )
    .unwrap()
}

fn trial(registry: &Registry) -> Trial {
    library().trial(registry).unwrap()
}

/// The heuristic generator's rewards for overtaking, four samples.
fn heuristic_rewards(registry: &Registry) -> Vec<(String, String)> {
    let prompts = Prompts::embedded();
    let agents = Agents::new(&Heuristic, &prompts);
    let scenario = ScenarioInfo::with_default_text(ogr_sim::Scenario::Overtaking);
    let ra = RewardAnalystContext {
        plan: Default::default(),
        scenario: scenario.clone(),
        stage: 1,
        objective: "drive safely to the goal".into(),
        variables: variables_of(registry),
        trajectories: vec![],
        metrics: vec![],
        previous_script: None,
        dialogue: vec![],
    };
    let analysis = agents
        .analyse_reward(&ra, Call::text(1, 0, 0))
        .unwrap()
        .value;
    (0..4u32)
        .map(|sample| {
            let ctx = RewardGeneratorContext {
                plan: Default::default(),
                scenario: scenario.clone(),
                stage: 1,
                variables: variables_of(registry),
                analysis: analysis.clone(),
                trajectories: vec![],
                metrics: vec![],
                previous_script: None,
                dialogue: vec![],
            };
            let r = agents
                .generate_reward(
                    &ctx,
                    registry,
                    &Limits::default(),
                    &AcceptAll,
                    Call::text(1, sample, 7 + sample as u64),
                )
                .unwrap();
            (format!("heuristic sample {sample}"), r.value.script)
        })
        .collect()
}

/// Every shipped reward: the examples, the expert reward, the heuristic generator's
/// and the sandbox's corpus of model-style rewards.
fn shipped(registry: &Registry) -> Vec<ScriptSource> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut out = vec![
        ScriptSource::load(&root.join("examples/rewards/overtaking.rhai")).unwrap(),
        ScriptSource::load(&root.join("examples/rewards/overtaking.wat")).unwrap(),
        ScriptSource::rhai("engine/rewards/expert.rhai", EXPERT_REWARD),
    ];
    for (name, script) in heuristic_rewards(registry) {
        out.push(ScriptSource::rhai(name, script));
    }
    let mut corpus: Vec<_> = std::fs::read_dir(root.join("sandbox/tests/corpus"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rhai"))
        .collect();
    corpus.sort();
    out.extend(corpus.iter().map(|p| ScriptSource::load(p).unwrap()));
    out
}

#[test]
fn shipped_rewards_cost_a_tenth_of_the_budget_or_less() {
    let registry = registry();
    let trial = trial(&registry);
    let limits = Limits::default();
    let (mut worst_rhai, mut worst_wasm) = (0.0f64, 0.0f64);
    let mut checked = 0;
    println!(
        "mean cost per evaluation on {} reference frames (overtaking, pure pursuit):",
        trial.frames.len()
    );
    for source in shipped(&registry) {
        let c = check_on(&source, &registry, &limits, &trial)
            .unwrap_or_else(|e| panic!("{}: {e}", source.origin));
        // Corpus scripts asking for a variable the registry lacks are not bound.
        let Some(cost) = c.cost else { continue };
        checked += 1;
        let origin = source.origin.rsplit('/').next().unwrap_or(&source.origin);
        println!(
            "  {origin:<36} {:>8.1} {} (max {})",
            cost.mean, cost.unit, cost.max
        );
        let worst = match cost.unit {
            CostUnit::RhaiOperations => &mut worst_rhai,
            CostUnit::WasmFuel => &mut worst_wasm,
        };
        *worst = worst.max(cost.mean);
        assert!(
            cost.mean * 10.0 <= cost.budget as f64,
            "{}: {cost}",
            source.origin
        );
    }
    println!(
        "{checked} rewards; costliest: {worst_rhai:.0} Rhai operations (budget {}), {worst_wasm:.0} fuel (budget {})",
        limits.max_mean_operations, limits.wasm_max_mean_fuel
    );
    assert!(checked >= 40, "{checked}");
}

#[test]
fn a_sane_reward_failing_only_on_an_impossible_default_is_accepted_with_a_warning() {
    let registry = registry();
    let trial = trial(&registry);
    let limits = Limits::default();
    let cases = [
        (
            "speed_limit",
            "fn reward(obs) { #{ speed: obs.ego_speed / obs.speed_limit } }",
        ),
        (
            "route_length",
            "fn reward(obs) { #{ progress: obs.progress / obs.route_length - 0.001 * obs.distance_to_goal } }",
        ),
        (
            "lane_count",
            "fn reward(obs) { #{ lanes: 1.0 * (4 / obs.lane_count) } }",
        ),
        (
            "route_length",
            "fn reward(obs) {\n  if obs.route_length <= 0.0 { throw \"no route\"; }\n  #{ progress: obs.progress_step }\n}",
        ),
    ];
    for (variable, script) in cases {
        let source = ScriptSource::rhai("sane.rhai", script);
        // On the defaults alone (no recorded frames) it is refused, as before.
        assert!(check(&source, &registry, &limits).is_err(), "{script}");
        let c = check_on(&source, &registry, &limits, &trial)
            .unwrap_or_else(|e| panic!("{script}: refused: {e}"));
        let w: Vec<String> = c.warnings.iter().map(|w| w.to_string()).collect();
        assert_eq!(w.len(), 1, "{script}: {w:?}");
        assert!(
            w[0].contains("on the registry's defaults the script fails")
                && w[0].contains(&format!("read as 0: `{variable}` (no default"))
                && w[0].contains(&format!("all {} recorded frames", trial.frames.len()))
                // Only the variable that alone makes the defaults fail is named.
                && w[0].matches("(no default").count() == 1,
            "{script}: {}",
            w[0]
        );
    }
}

#[test]
fn a_reward_failing_on_a_real_frame_is_refused_naming_the_frame() {
    let registry = registry();
    let trial = trial(&registry);
    let collision = registry.index_of("collision").unwrap();
    let first = trial
        .frames
        .iter()
        .find(|f| f.frame.get(collision) != 0.0)
        .expect("the reference episodes collide");
    let script =
        "fn reward(obs) {\n  if obs.collision { throw \"crashed\"; }\n  #{ alive: 0.1 }\n}";
    let e = check_on(
        &ScriptSource::rhai("crash.rhai", script),
        &registry,
        &Limits::default(),
        &trial,
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains(&format!("on the recorded frame at {}", first.site))
            && text.contains("crashed")
            && text.contains("crash.rhai:2:"),
        "{text}"
    );
}

/// A reward spending about `n` loop rounds per evaluation in the interpreter (a
/// `while` loop is outside the compiled subset).
fn looping(n: u64) -> String {
    format!("fn reward(obs) {{\n  let i = 0;\n  while i < {n} {{ i += 1; }}\n  #{{ speed: obs.speed_ratio }}\n}}")
}

#[test]
fn the_costliest_reward_the_budget_admits_audits_in_bounded_time() {
    let registry = registry();
    let library = library();
    let trial = library.trial(&registry).unwrap();
    let limits = Limits::default();
    let cost = |n: u64| {
        check_on(
            &ScriptSource::rhai("loop.rhai", looping(n)),
            &registry,
            &Limits {
                max_mean_operations: u64::MAX / 1_000_000,
                ..Limits::default()
            },
            &trial,
        )
        .unwrap()
        .cost
        .unwrap()
        .mean
    };
    // Operations grow linearly with the rounds: aim at 95 % of the budget.
    let (c1, c2) = (cost(100), cost(200));
    let per_round = (c2 - c1) / 100.0;
    let n = ((0.95 * limits.max_mean_operations as f64 - c1) / per_round) as u64 + 100;
    let source = ScriptSource::rhai("worst.rhai", looping(n));
    let (c, program) = check_and_compile_on(&source, &registry, &limits, &trial).unwrap();
    let mut program = program.unwrap();
    let t = Instant::now();
    audit(&mut program, &registry, &library).unwrap();
    let frames: usize = library.episodes.iter().map(|e| e.steps.len()).sum();
    println!(
        "worst admitted reward ({n} loop rounds, {}): audit of {frames} frames in {:.1} s",
        c.cost.unwrap(),
        t.elapsed().as_secs_f64()
    );
    // Over the budget by a fifth, and near the per-evaluation limit (the kind of
    // reward that made an audit take a minute): refused with the measured cost, the
    // budget and the knob, in bounded time.
    for rounds in [n * 6 / 5, n * 15] {
        let t = Instant::now();
        let e = check_on(
            &ScriptSource::rhai("costly.rhai", looping(rounds)),
            &registry,
            &limits,
            &trial,
        )
        .unwrap_err()
        .to_string();
        println!("refused in {:.2} s: {e}", t.elapsed().as_secs_f64());
        assert!(
            e.contains("Rhai operations per evaluation on average")
                && e.contains(&format!("the budget is {}", limits.max_mean_operations))
                && e.contains("max_mean_operations"),
            "{e}"
        );
    }
    // The same in WebAssembly: a loop of 10,000 rounds a step, within the fuel of one
    // evaluation, over the mean budget.
    let wat = r#"(module
  (import "obs" "speed_ratio" (func $r (result f64)))
  (import "reward" "speed" (func $s (param f64)))
  (func (export "reward") (local $i i64)
    (loop $l
      (local.set $i (i64.add (local.get $i) (i64.const 1)))
      (br_if $l (i64.lt_s (local.get $i) (i64.const 10000))))
    (call $s (call $r))))"#;
    let e = check_on(
        &ScriptSource::wasm("costly.wat", wat),
        &registry,
        &limits,
        &trial,
    )
    .unwrap_err()
    .to_string();
    println!("{e}");
    assert!(
        e.contains("units of WebAssembly fuel per evaluation on average")
            && e.contains(&format!("the budget is {}", limits.wasm_max_mean_fuel))
            && e.contains("wasm_max_mean_fuel"),
        "{e}"
    );
}
