//! Throughput of reduced scenes against the full model (issue 6 item 3: "model only what a scene
//! needs"). Not a test: a timing run, best of several interleaved repeats on one thread.
//!
//! `cargo run --release --example reduced_scenes [L ...]`
//!
//! All variants start from the same flowing state of the paper scene (θ = 22°, H = 50, BC1,
//! e_p = 0.92, k_n = 2×10⁵, dt = 10⁻⁴, warmed up 20 τ from a Bagnold start) and are timed over
//! the next 0.2 τ (2000 steps) each repeat (short, so the state barely changes), so they see the same contacts:
//! - full: μ = 0.5, tangential history, rotation, base;
//! - mu0: μ = 0 (the engine then integrates neither the tangential history nor rotation: nothing
//!   can exert a torque, so both go together in this engine);
//! - nobase: full law, the base disks removed (the pile starts to fall freely: over 0.2 τ it drops
//!   ½ g cos θ t² ≈ 0.02 σ and keeps its contacts);
//! - mu0_nobase: both reductions.
//!
//! Measured (2026-12-12, best of 15, one thread; M particle-steps/s, ratio to full):
//! engine before the list/leapfrog optimisations, load 1.6–1.9: L = 20: full 65.9, mu0 97.4 (1.48),
//! nobase 66.5 (1.01), mu0_nobase 100.9 (1.53); L = 80: full 53.5, mu0 74.9 (1.40), nobase 55.8
//! (1.04), mu0_nobase 77.1 (1.44). Merged engine (main 09:19), load 6.6–7.9 (noisy): L = 20: full
//! 75.2, mu0 161.0 (2.14), nobase 89.2, mu0_nobase 123.7; L = 80: full 81.9, mu0 152.4 (1.86).
//!
//! Each repeat rebuilds every variant from the same snapshot (fresh contact history for all).
use granstudy::bench::{flowing_scene, paper_law, BenchConfig};
use granstudy::dem::{ContactLaw, Particles, Scene, Simulation};
use std::time::Instant;

/// (particle-steps/s, listed disk pairs after, contacts after, list rebuilds).
fn time_variant(
    scene: &Scene,
    law: ContactLaw,
    p: &Particles,
    cfg: &BenchConfig,
    steps: u64,
) -> (f64, usize, usize, u64) {
    let mut sim = Simulation::new(scene.clone(), law, p.clone(), cfg.controls).expect("variant");
    let t0 = Instant::now();
    sim.step(steps).expect("step");
    let s = t0.elapsed().as_secs_f64();
    let pairs = sim.listed_pairs();
    let rebuilds = sim.rebuilds();
    let contacts = sim.frame().contacts.len();
    (p.len() as f64 * steps as f64 / s, pairs, contacts, rebuilds)
}

fn main() {
    let lengths: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let lengths = if lengths.is_empty() {
        vec![20.0, 80.0]
    } else {
        lengths
    };
    let repeats = 15;
    let steps = 2_000;
    println!(
        "{:>6} {:>6} {:>12} {:>14} {:>10} {:>10} {:>10} {:>9}",
        "L", "N", "variant", "best M p-s/s", "vs full", "pairs", "contacts", "rebuilds"
    );
    for l in lengths {
        let cfg = BenchConfig::default();
        let sim = flowing_scene(&cfg, l, paper_law()).expect("flowing scene");
        let p = sim.particles().clone();
        let full_scene = sim.scene().clone();
        let no_base = Scene {
            base: Vec::new(),
            floor: None,
            ..full_scene.clone()
        };
        let full = paper_law();
        let mu0 = ContactLaw { mu: 0.0, ..full };
        let variants: [(&str, &Scene, ContactLaw); 4] = [
            ("full", &full_scene, full),
            ("mu0", &full_scene, mu0),
            ("nobase", &no_base, full),
            ("mu0_nobase", &no_base, mu0),
        ];
        let mut best = [0.0f64; 4];
        let mut diag = [(0usize, 0usize, 0u64); 4];
        for _ in 0..repeats {
            for (k, (_, sc, law)) in variants.iter().enumerate() {
                let (r, pairs, contacts, rebuilds) = time_variant(sc, *law, &p, &cfg, steps);
                best[k] = best[k].max(r);
                diag[k] = (pairs, contacts, rebuilds);
            }
        }
        for (k, (name, _, _)) in variants.iter().enumerate() {
            println!(
                "{:>6} {:>6} {:>12} {:>14.2} {:>10.3} {:>10} {:>10} {:>9}",
                l,
                p.len(),
                name,
                best[k] / 1e6,
                best[k] / best[0],
                diag[k].0,
                diag[k].1,
                diag[k].2
            );
        }
    }
}
