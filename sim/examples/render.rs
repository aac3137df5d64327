//! Writes demo clips and key frames for every scenario into a folder.
//! `cargo run -p ogr-sim --release --example render -- [DIR] [SEED]`
use ogr_sim::render::render_demo_clip;
use ogr_sim::scenario::Scenario;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/ogr-render".into()),
    );
    let seed: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    std::fs::create_dir_all(&dir)?;
    let cases = [
        (Scenario::Overtaking, "high/mode2"),
        (Scenario::Merging, "medium/mode1"),
        (Scenario::Intersection, "medium/left"),
        (Scenario::Intersection, "low/right"),
        (Scenario::Intersection, "low/straight"),
    ];
    for (sc, task) in cases {
        let task: ogr_sim::Task = task.parse()?;
        let name = format!("{sc}_{}", task.to_string().replace('/', "_"));
        let clip = render_demo_clip(sc, task, seed, 400, &dir.join(format!("{name}.gif")))?;
        println!(
            "{}: {} frames, outcome {:?}",
            clip.path.display(),
            clip.frames,
            clip.outcome
        );
        for steps in [30usize, 60] {
            render_demo_clip(
                sc,
                task,
                seed,
                steps,
                &dir.join(format!("{name}_{steps}.png")),
            )?;
        }
    }
    Ok(())
}
