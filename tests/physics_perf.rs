//! Throughput probe (ignored by default; the real benchmark is `cargo bench --bench engine`):
//! `GRANSTUDY_BENCH_L=20 cargo test --release --test physics_perf -- --ignored --nocapture`.
//! Optional: GRANSTUDY_BENCH_WARM (τ), GRANSTUDY_BENCH_AMP (Bagnold amplitude),
//! GRANSTUDY_BENCH_SKIN (σ), GRANSTUDY_BENCH_PSTEPS (particle-steps per repeat), GRANSTUDY_BENCH_REPEATS,
//! GRANSTUDY_BENCH_TILE (tile wider strips from this length), GRANSTUDY_BENCH_MU (friction)..
use granstudy::bench::{run_bench, BenchConfig};

fn env<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::var(name).ok().and_then(|s| s.parse().ok())
}

#[test]
#[ignore]
fn throughput_probe() {
    let mut cfg = BenchConfig {
        repeats: 5,
        ..BenchConfig::default()
    };
    if let Ok(s) = std::env::var("GRANSTUDY_BENCH_L") {
        cfg.lengths = s.split(',').filter_map(|v| v.trim().parse().ok()).collect();
    }
    if let Some(v) = env("GRANSTUDY_BENCH_WARM") {
        cfg.warmup_tau = v;
    }
    if let Some(v) = env("GRANSTUDY_BENCH_AMP") {
        cfg.amplitude = v;
    }
    if let Some(v) = env("GRANSTUDY_BENCH_SKIN") {
        cfg.controls.skin = v;
    }
    if let Some(v) = env("GRANSTUDY_BENCH_PSTEPS") {
        cfg.measure_particle_steps = v;
    }
    if let Some(v) = env("GRANSTUDY_BENCH_TILE") {
        cfg.tile_from = Some(v);
    }
    if let Some(v) = env::<f64>("GRANSTUDY_BENCH_MU") {
        cfg.law.mu = v;
    }
    if let Some(v) = env("GRANSTUDY_BENCH_REPEATS") {
        cfg.repeats = v;
    }
    let t0 = std::time::Instant::now();
    let r = run_bench(&cfg, &mut |s| {
        eprintln!("[{:7.1} s] {s}", t0.elapsed().as_secs_f64())
    })
    .expect("bench");
    for x in r {
        println!("{x:?}");
    }
}
