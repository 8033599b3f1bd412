//! Throughput probe (ignored by default; the real benchmark is `cargo bench --bench engine`):
//! `GRANSTUDY_BENCH_L=20 cargo test --release --test physics_perf -- --ignored --nocapture`.
use granstudy::bench::{run_bench, BenchConfig};

#[test]
#[ignore]
fn throughput_probe() {
    let lengths: Vec<f64> = std::env::var("GRANSTUDY_BENCH_L")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![20.0]);
    let warm: f64 = std::env::var("GRANSTUDY_BENCH_WARM")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let cfg = BenchConfig {
        lengths,
        warmup_tau: warm,
        repeats: 5,
        ..BenchConfig::default()
    };
    let r = run_bench(&cfg, &mut |s| eprintln!("{s}")).expect("bench");
    for x in r {
        println!("{x:?}");
    }
}
