//! One PPO update phase with the paper's networks, timed: `cargo run --release -p
//! ogr-policy --example update_phase -- [OBS_LEN SAMPLES MINIBATCHES EPOCHS REPS]`
//! (default: the paper preset's 66 values, 1,024 samples, 8 minibatches, 50 epochs), each
//! way of running it ([`ogr_policy::bench::UpdatePath`]) in turn, in one process.

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ogr_policy::Result<()> {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let a: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    let get = |i: usize, d: usize| a.get(i).copied().unwrap_or(d);
    let (obs, samples, mb, epochs, reps) =
        (get(0, 66), get(1, 1024), get(2, 8), get(3, 50), get(4, 3));
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|x| x.parse::<usize>().is_err())
        .collect();
    let mut candle_ms = None;
    for path in ogr_policy::bench::UpdatePath::ALL {
        if !only.is_empty() && !only.iter().any(|w| w == path.key()) {
            continue;
        }
        let ms = ogr_policy::bench::update_phase_ms(obs, samples, mb, epochs, reps, path)?;
        let base = *candle_ms.get_or_insert(ms);
        println!(
            "update phase ({}): {obs} obs values, {samples} samples, {epochs} epochs x {mb} minibatches of {}: {ms:.1} ms (median of {reps}), {:.2}x the candle path",
            path.name(),
            samples.div_ceil(mb),
            base / ms
        );
    }
    Ok(())
}
