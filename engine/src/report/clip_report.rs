//! The clip section of a stage in `report.md`: every branch's clips with the outcome,
//! what the behaviour summary says, the scoring agent's score and its reasons, and the
//! distribution of the stage's scores (they must spread for the reflection to use them).

use crate::memory::{Memory, MemoryError, RunId};
use crate::run_dir::RunDir;
use crate::run_view::{read_clip_summary, scored_clips};
use std::fmt::Write as _;
use std::path::Path;

/// Min, mean, max and standard deviation of `v` (None when empty).
pub fn spread(v: &[f64]) -> Option<(f64, f64, f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((min, mean, max, sd))
}

/// The markdown of stage `stage`'s clips (empty when it recorded none).
pub fn section(
    rd: &RunDir,
    memory: &Memory,
    run: RunId,
    stage: u32,
) -> Result<String, MemoryError> {
    let mut rows = String::new();
    let mut values = Vec::new();
    // Branches in order until one the stage never had (as the stage table counts them).
    let mut b = 0;
    loop {
        let clips = scored_clips(memory, run, stage, b)?;
        if clips.is_empty()
            && memory.episode_count(run, stage, b)? == 0
            && memory.branch_failure(run, stage, b)?.is_none()
            && memory.reward_components(run, stage, b)?.is_empty()
        {
            break;
        }
        for (k, (c, score)) in clips.iter().enumerate() {
            let score = score.as_ref();
            if let Some(s) = score {
                values.push(s.score);
            }
            let shown = read_clip_summary(Path::new(&c.path))
                .and_then(|i| i.behaviour.collision_cause.map(|x| x.phrase().to_string()))
                .unwrap_or_default();
            let _ = writeln!(
                rows,
                "| {b} | [{k}]({}) | {} | {}{} | {} | {} |",
                rd.relative(Path::new(&c.path)),
                c.task,
                c.outcome,
                if shown.is_empty() {
                    String::new()
                } else {
                    format!(": {shown}")
                },
                score.map_or("-".into(), |s| format!("{:.1}", s.score)),
                score.map_or("not scored".into(), |s| s
                    .reasons
                    .join("; ")
                    .replace('|', "/")),
            );
        }
        b += 1;
    }
    if rows.is_empty() {
        return Ok(String::new());
    }
    let mut md = String::from("#### Clips\n\n");
    match spread(&values) {
        Some((min, mean, max, sd)) => {
            let _ = writeln!(
                md,
                "Behaviour scores over {} clip(s): min {min:.1}, mean {mean:.1}, max {max:.1}, standard deviation {sd:.2}.\n",
                values.len()
            );
        }
        None => md.push_str("No clip was scored.\n\n"),
    }
    md.push_str(
        "| branch | clip | task | outcome | score | reasons |\n|---:|---:|---|---|---:|---|\n",
    );
    md.push_str(&rows);
    md.push('\n');
    Ok(md)
}
