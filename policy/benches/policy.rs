//! `cargo bench -p ogr-policy`: PPO training throughput, paper-network update time and
//! batched inference latency (plain `Instant` timing; see `ogr_policy::bench`).

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    // Small networks run fastest on one thread; respect an explicit setting.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    // `cargo bench` passes `--bench`; any other argument is taken as a filter and ignored.
    match ogr_policy::bench::run(ogr_policy::bench::BenchOptions::default()) {
        Ok(report) => print!("{report}"),
        Err(e) => {
            eprintln!("benchmark failed: {e}");
            std::process::exit(1);
        }
    }
}
