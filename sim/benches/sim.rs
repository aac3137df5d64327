//! `cargo bench -p ogr-sim`: prints the simulator's figures (see `ogr_sim::bench`).
//! Pass `--quick` for a short run.

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let cfg = if quick {
        ogr_sim::bench::BenchConfig::quick()
    } else {
        ogr_sim::bench::BenchConfig::default()
    };
    match ogr_sim::bench::run(&cfg) {
        Ok(r) => print!("{r}"),
        Err(e) => {
            eprintln!("benchmark failed: {e}");
            std::process::exit(1);
        }
    }
}
