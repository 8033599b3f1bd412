//! `cargo bench --bench engine`: particle-steps per second of the steady paper scene (one core).
//! The numbers are printed by `granstudy::bench::run_bench`; divan times one step batch.
use granstudy::bench::{flowing_scene, paper_law, run_bench, BenchConfig};

fn main() {
    let lengths: Vec<f64> = std::env::var("GRANSTUDY_BENCH_L")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![20.0, 80.0, 320.0, 1280.0]);
    let cfg = BenchConfig {
        lengths,
        ..BenchConfig::default()
    };
    match run_bench(&cfg, &mut |s| eprintln!("{s}")) {
        Ok(rs) => {
            println!(
                "{:>8} {:>8} {:>14} {:>14} {:>10}",
                "L", "N", "best M/s", "median M/s", "ns/p-step"
            );
            for (l, r) in cfg.lengths.iter().zip(&rs) {
                println!(
                    "{:>8} {:>8} {:>14.2} {:>14.2} {:>10.2}",
                    l,
                    r.n_particles,
                    r.particle_steps_per_s / 1e6,
                    r.median_particle_steps_per_s / 1e6,
                    r.ns_per_particle_step
                );
            }
        }
        Err(e) => eprintln!("benchmark failed: {e}"),
    }
    divan::main();
}

/// 1000 steps of the flowing L = 20 scene (N = 1000).
#[divan::bench(sample_count = 5, sample_size = 1)]
fn paper_scene_1000_steps(b: divan::Bencher) {
    let cfg = BenchConfig {
        warmup_tau: 5.0,
        ..BenchConfig::default()
    };
    let mut sim = flowing_scene(&cfg, 20.0, paper_law()).expect("bench scene");
    b.bench_local(|| sim.step(1000).expect("step"));
}
