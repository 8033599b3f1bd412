//! Bad input never crashes, over cache files: truncated, bit-flipped and
//! garbage Parquet files, meta.json, summary.toml and checkpoints in a cache entry give a clear
//! error or a recomputation, never a panic; a corrupt entry is never used. Also `SampleStore` and
//! series tables built from random tables. (Manifest fuzzing: tests/manifest_fuzz.rs.)
//!
//! Cases per run (proptest, fixed counts, bounded for CI): 300 Parquet mutations, 48 corrupt
//! cache entries (each recomputed or reported as missing), 48 bad-content entries with matching
//! checksums, 200 checkpoint mutations, 300 random tables, 200 edited sample tables.
mod common;
use common::*;
use granstudy::cache::{Cache, Lookup, Meta, Stage};
use granstudy::measure::{self, SampleStore};
use granstudy::pipeline;
use granstudy::study::averaging::profile_inputs;
use granstudy::study::simulate::run_sim;
use granstudy::study::{checkpoint, tables, Plan, RunOptions, RunSpec};
use granstudy::table::{Column, Table};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

/// A computed smoke study (cache + outputs) and a checkpoint of point 0 in averaging.
struct Base {
    _dir: tempfile::TempDir,
    root: PathBuf,
    plan: Plan,
    ckpt: Vec<u8>,
    ckpt_key: String,
}

fn base() -> &'static Base {
    static B: OnceLock<Base> = OnceLock::new();
    B.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().to_path_buf();
        std::fs::write(root.join("study.toml"), smoke_text()).unwrap();
        let plan = Plan::load(&root.join("study.toml")).unwrap();
        pipeline::run_study(&plan, &opts(&root), &AtomicBool::new(false)).unwrap();
        let spec = &plan.points[0].spec;
        let key = granstudy::study::keys::sim_key(spec);
        let mut ckpt = Vec::new();
        let mut n = 0;
        let _ = run_sim(spec, None, &mut |p, st| {
            n += 1;
            if n == 60 {
                let h = checkpoint::Header {
                    key: key.clone(),
                    granstudy_version: String::new(),
                    codec: checkpoint::codec(),
                    wall_s: 1.0,
                    resumes: 0,
                    t: p.t,
                    steps: p.steps,
                    created_unix: 0,
                    origin: None,
                };
                ckpt = checkpoint::file_bytes(&h, &checkpoint::encode_state(st));
                return false;
            }
            true
        });
        assert!(!ckpt.is_empty());
        Base {
            _dir: dir,
            root,
            plan,
            ckpt,
            ckpt_key: key,
        }
    })
}

fn opts(root: &Path) -> RunOptions {
    RunOptions {
        cache_dir: root.join("cache"),
        reports_dir: root.join("reports"),
        jobs: 1,
        only: None,
        point: None,
        report: false,
        plain: true,
        quiet: true,
        threads: 1,
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let t = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

/// A mutation of a file's bytes.
#[derive(Debug, Clone)]
enum Mutation {
    Truncate(f64),
    Flip(Vec<(f64, u8)>),
    Garbage(f64, Vec<u8>),
    Empty,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0.0..1.0f64).prop_map(Mutation::Truncate),
        prop::collection::vec((0.0..1.0f64, 0..8u8), 1..8).prop_map(Mutation::Flip),
        (0.0..1.0f64, prop::collection::vec(any::<u8>(), 1..64))
            .prop_map(|(a, b)| Mutation::Garbage(a, b)),
        Just(Mutation::Empty),
    ]
}

fn apply(m: &Mutation, b: &[u8]) -> Vec<u8> {
    let mut v = b.to_vec();
    if v.is_empty() {
        return v;
    }
    let at = |f: f64, n: usize| ((f * n as f64) as usize).min(n.saturating_sub(1));
    match m {
        Mutation::Truncate(f) => v.truncate(at(*f, b.len())),
        Mutation::Flip(bits) => {
            for (f, bit) in bits {
                let i = at(*f, v.len());
                v[i] ^= 1 << bit;
            }
        }
        Mutation::Garbage(f, g) => {
            let i = at(*f, v.len());
            for (k, x) in g.iter().enumerate() {
                if i + k < v.len() {
                    v[i + k] = *x;
                }
            }
        }
        Mutation::Empty => v.clear(),
    }
    v
}

/// Run `f`, failing the test (with the panic message) if it panics.
fn no_panic<T>(what: &str, f: impl FnOnce() -> T) -> T {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(v) => v,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            panic!("{what} panicked: {msg}")
        }
    }
}

/// Whatever a table holds: decoding it as samples or series and profiling what decodes must not
/// panic.
fn consume_table(t: &Table, spec: &RunSpec) {
    no_panic("series_from_table", || {
        let _ = tables::series_from_table(t);
    });
    let store = no_panic("SampleStore::from_table", || SampleStore::from_table(t));
    if let Ok(store) = store {
        let (ctx, set) = profile_inputs(spec);
        no_panic("compute_profiles", || {
            let _ = measure::compute_profiles(&store, &[], &ctx, &set);
        });
    }
}

/// The Parquet files of the base study.
fn parquet_files() -> Vec<PathBuf> {
    let b = base();
    let mut v = Vec::new();
    for stage in ["sim", "profile"] {
        for e in entries(&b.root.join("cache"), stage) {
            for f in result_files(&e) {
                if f.ends_with(".parquet") {
                    v.push(e.join(f));
                }
            }
        }
    }
    v.push(b.root.join("reports/smoke/profiles.parquet"));
    v.push(b.root.join("reports/smoke/series.parquet"));
    v
}

/// (stage, key, entry dir, file) of every file of every entry, meta.json included.
fn entry_files(root: &Path) -> Vec<(Stage, String, PathBuf, String)> {
    let mut v = Vec::new();
    for (stage, name) in [(Stage::Sim, "sim"), (Stage::Profile, "profile")] {
        for e in entries(&root.join("cache"), name) {
            let key = e.file_name().unwrap().to_string_lossy().to_string();
            for f in std::fs::read_dir(&e).unwrap().flatten() {
                v.push((
                    stage,
                    key.clone(),
                    e.clone(),
                    f.file_name().to_string_lossy().to_string(),
                ));
            }
        }
    }
    v.sort_by(|a, b| (a.0.dir(), &a.1, &a.3).cmp(&(b.0.dir(), &b.1, &b.3)));
    v
}

fn point_of_key(plan: &Plan, stage: Stage, key: &str) -> usize {
    plan.points
        .iter()
        .position(|p| {
            let sk = granstudy::study::keys::sim_key(&p.spec);
            match stage {
                Stage::Sim => sk == key,
                Stage::Profile => granstudy::study::keys::profile_key(&sk, &p.spec) == key,
            }
        })
        .expect("entry of a study point")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
    #[test]
    fn mutated_parquet_files_are_errors_not_panics(which in 0..64usize, m in mutation()) {
        let files = parquet_files();
        let f = &files[which % files.len()];
        let bytes = apply(&m, &std::fs::read(f).unwrap());
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.parquet");
        std::fs::write(&p, &bytes).unwrap();
        let got = no_panic("read_table", || granstudy::store::read_table(&p));
        if let Ok(t) = got {
            consume_table(&t, &base().plan.points[0].spec);
        } else if let Err(e) = got {
            // The error names the file.
            prop_assert!(e.to_string().contains("x.parquet"), "{e}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn corrupt_cache_entries_are_flagged_never_used_and_recomputed(which in 0..64usize, m in mutation()) {
        let b = base();
        let d = tempfile::tempdir().unwrap();
        copy_dir(&b.root.join("cache"), &d.path().join("cache"));
        let files = entry_files(d.path());
        let (stage, key, dir, name) = files[which % files.len()].clone();
        let orig = std::fs::read(dir.join(&name)).unwrap();
        let bytes = apply(&m, &orig);
        prop_assume!(bytes != orig);
        std::fs::write(dir.join(&name), &bytes).unwrap();
        let cache = Cache::new(d.path().join("cache"));
        // Flagged: lookup and verify both say corrupt.
        let l = no_panic("lookup", || cache.lookup(stage, &key));
        // meta.json included: it is checked against its sidecar checksum, so a flip in a
        // record-only field (host, wall_s, info…) is caught like one in a data file.
        prop_assert!(matches!(l, Lookup::Corrupt(_)), "{name}: {l:?}");
        prop_assert_eq!(cache.verify_all().len(), 1);
        // Never used: the report stage lists the point as missing.
        let i = point_of_key(&b.plan, stage, &key);
        let (_, missing) = no_panic("report_study", || {
            pipeline::report_study(&b.plan, &cache, &d.path().join("reports"), false, false)
        })
        .unwrap();
        prop_assert!(missing.iter().any(|m| m.index == i), "{missing:?}");
        // Recomputed (profile entries only here: seconds; sim entries: the deterministic test
        // below and tests/pipeline.rs), bit-identical to the original.
        if stage == Stage::Profile {
            let out = no_panic("run_study", || pipeline::run_study(&b.plan, &opts(d.path()), &AtomicBool::new(false))).unwrap();
            prop_assert_eq!((out.run.sim_computed, out.run.profile_computed), (0, 1));
            prop_assert!(cache.verify_all().is_empty());
            assert_caches_bitwise(&b.root.join("cache"), &d.path().join("cache"));
        }
    }
}

/// Rewrite `name`'s checksum in the entry's meta.json so the entry verifies as complete.
fn fix_checksum(dir: &Path, name: &str) {
    use sha2::Digest;
    let mp = dir.join("meta.json");
    let mut meta: Meta = serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    let b = std::fs::read(dir.join(name)).unwrap();
    let sum = granstudy::cache::hex(&sha2::Sha256::digest(&b));
    meta.files.insert(
        name.into(),
        granstudy::cache::FileSum {
            sha256: sum,
            bytes: b.len() as u64,
        },
    );
    let text = serde_json::to_string_pretty(&meta).unwrap();
    std::fs::write(&mp, &text).unwrap();
    std::fs::write(
        dir.join(granstudy::cache::META_SUM),
        granstudy::cache::meta_sum(text.as_bytes()),
    )
    .unwrap();
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn bad_content_with_matching_checksums_gives_errors_not_panics(which in 0..64usize, m in mutation()) {
        let b = base();
        let d = tempfile::tempdir().unwrap();
        copy_dir(&b.root.join("cache"), &d.path().join("cache"));
        // The seal of meta.json is rewritten by fix_checksum itself.
        let files: Vec<_> = entry_files(d.path()).into_iter().filter(|f| f.3 != "meta.json" && f.3 != granstudy::cache::META_SUM).collect();
        let (stage, key, dir, name) = files[which % files.len()].clone();
        let orig = std::fs::read(dir.join(&name)).unwrap();
        std::fs::write(dir.join(&name), apply(&m, &orig)).unwrap();
        fix_checksum(&dir, &name);
        let cache = Cache::new(d.path().join("cache"));
        // An unreadable Parquet file is corrupt even with matching checksums (its footer is
        // opened on every lookup); anything else passes the lookup and must fail where it is read.
        let l = cache.lookup(stage, &key);
        prop_assert!(
            matches!(l, Lookup::Complete(_))
                || (name.ends_with(".parquet") && matches!(&l, Lookup::Corrupt(m) if m.contains(&name))),
            "{l:?}"
        );
        // The report stage reads profile.parquet, summary.toml and series.parquet.
        let r = no_panic("report_study", || {
            pipeline::report_study(&b.plan, &cache, &d.path().join("reports"), false, false)
        });
        if let Err(e) = &r {
            prop_assert!(!e.to_string().is_empty());
        }
        // The profile stage reads samples.parquet and series.parquet: recompute it.
        if stage == Stage::Sim {
            let i = point_of_key(&b.plan, stage, &key);
            let sk = granstudy::study::keys::sim_key(&b.plan.points[i].spec);
            let pk = granstudy::study::keys::profile_key(&sk, &b.plan.points[i].spec);
            std::fs::remove_dir_all(cache.entry_dir(Stage::Profile, &pk)).unwrap();
            let r = no_panic("run_study", || pipeline::run_study(&b.plan, &opts(d.path()), &AtomicBool::new(false)));
            if let Err(e) = &r {
                prop_assert!(e.to_string().contains("point") || e.to_string().contains(".parquet"), "{e}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
    #[test]
    fn mutated_checkpoints_are_rejected_never_panic(m in mutation(), payload_m in mutation()) {
        let b = base();
        let spec = &b.plan.points[0].spec;
        let bytes = apply(&m, &b.ckpt);
        // Raw corruption: the checksum rejects it.
        let r = no_panic("parse_file", || checkpoint::parse_file(&bytes, &b.ckpt_key).map(|_| ()));
        prop_assert_eq!(r.is_ok(), bytes == b.ckpt);
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.ckpt");
        std::fs::write(&p, &bytes).unwrap();
        let l = no_panic("load", || checkpoint::load(&p, &b.ckpt_key, spec).map(|o| o.is_some()));
        prop_assert_eq!(l.is_ok(), bytes == b.ckpt);
        // Corrupt payload behind a valid checksum (the decoder's own checks): never a panic.
        let (h, payload) = checkpoint::parse_file(&b.ckpt, &b.ckpt_key).unwrap();
        let bad = apply(&payload_m, payload);
        let f = checkpoint::file_bytes(&h, &bad);
        let (_, pl) = checkpoint::parse_file(&f, &b.ckpt_key).unwrap();
        no_panic("decode_state", || { let _ = checkpoint::decode_state(pl, spec); });
        // A foreign key is refused.
        prop_assert!(checkpoint::parse_file(&b.ckpt, "other").is_err());
    }
}

const NAMES: &[&str] = &[
    "block", "slab", "count", "mass", "area", "t", "ke", "phase", "junk", "cyx",
];
const KEYS: &[&str] = &[
    "sample.format",
    "sample.dy_fine",
    "sample.n_slabs",
    "sample.n_blocks",
    "sample.samples_per_block",
    "sample.sample_dt",
    "sample.length",
    "sample.n_flow",
    "sample.t_first",
    "sample.total_mass",
    "sample.n_clipped",
];
const VALUES: &[&str] = &[
    "",
    "0",
    "1",
    "2",
    "3",
    "-1",
    "1e308",
    "NaN",
    "inf",
    "0.25",
    "granstudy.sample.v1",
    "x",
    "18446744073709551615",
    "200001",
    "0.05",
    "1e-320",
];

fn random_table() -> impl Strategy<Value = Table> {
    (
        0..12usize,
        prop::collection::vec((0..NAMES.len(), 0..3u8), 0..8),
        prop::collection::vec((0..KEYS.len(), 0..VALUES.len()), 0..14),
        any::<u64>(),
    )
        .prop_map(|(rows, cols, meta, seed)| {
            let mut rng = Rng(seed);
            let mut t = Table::new();
            for (n, ty) in cols {
                let col = match ty {
                    0 => Column::F64(
                        (0..rows)
                            .map(|_| f64::from_bits(rng.next() >> (rng.next() % 64)))
                            .collect(),
                    ),
                    1 => Column::I64((0..rows).map(|_| rng.range(0, 4) as i64 - 1).collect()),
                    _ => Column::Str(
                        (0..rows)
                            .map(|_| ["transient", "average", ""][rng.range(0, 3) as usize].into())
                            .collect(),
                    ),
                };
                let _ = t.push(NAMES[n], col);
            }
            for (k, v) in meta {
                t.metadata.insert(KEYS[k].into(), VALUES[v].into());
            }
            t
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
    #[test]
    fn random_tables_never_panic_the_decoders(t in random_table()) {
        consume_table(&t, &base().plan.points[0].spec);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
    #[test]
    fn edited_sample_tables_never_panic(key in 0..KEYS.len(), val in 0..VALUES.len(), drop_col in 0..40usize, nan_at in any::<u64>(), what in 0..4u8) {
        let b = base();
        let e = &entries(&b.root.join("cache"), "sim")[0];
        let mut t = granstudy::store::read_table(&e.join("samples.parquet")).unwrap();
        match what {
            0 => { t.metadata.insert(KEYS[key].into(), VALUES[val].into()); }
            1 => {
                // Drop one column (rebuild without it).
                let mut u = Table::new();
                u.metadata = t.metadata.clone();
                for (i, (n, c)) in t.columns().enumerate() {
                    if i != drop_col % t.n_cols() { u.push(n, c.clone()).unwrap(); }
                }
                t = u;
            }
            2 => {
                // One value non-finite or huge.
                let mut u = Table::new();
                u.metadata = t.metadata.clone();
                let r = (nan_at as usize) % t.n_rows().max(1);
                for (i, (n, c)) in t.columns().enumerate() {
                    let c = match c {
                        Column::F64(v) if i == drop_col % t.n_cols() => {
                            let mut v = v.clone();
                            if let Some(x) = v.get_mut(r) { *x = [f64::NAN, f64::INFINITY, 1e308, -1e308][(nan_at % 4) as usize]; }
                            Column::F64(v)
                        }
                        c => c.clone(),
                    };
                    u.push(n, c).unwrap();
                }
                t = u;
            }
            _ => {
                // Fewer rows than the metadata says.
                let keep = (nan_at as usize) % t.n_rows().max(1);
                let mut u = Table::new();
                u.metadata = t.metadata.clone();
                for (n, c) in t.columns() {
                    let c = match c {
                        Column::F64(v) => Column::F64(v[..keep].to_vec()),
                        Column::I64(v) => Column::I64(v[..keep].to_vec()),
                        Column::Str(v) => Column::Str(v[..keep].to_vec()),
                    };
                    u.push(n, c).unwrap();
                }
                t = u;
            }
        }
        consume_table(&t, &b.plan.points[0].spec);
    }
}

#[test]
fn a_corrupt_sim_entry_is_recomputed_bit_identically() {
    // Deterministic: a flipped byte in samples.parquet and a truncated meta.json.
    let b = base();
    for (file, cut) in [("samples.parquet", false), ("meta.json", true)] {
        let d = tempfile::tempdir().unwrap();
        copy_dir(&b.root.join("cache"), &d.path().join("cache"));
        let e = &entries(&d.path().join("cache"), "sim")[0];
        let mut bytes = std::fs::read(e.join(file)).unwrap();
        if cut {
            bytes.truncate(bytes.len() / 2);
        } else {
            let i = bytes.len() / 3;
            bytes[i] ^= 0x10;
        }
        std::fs::write(e.join(file), bytes).unwrap();
        let out = pipeline::run_study(&b.plan, &opts(d.path()), &AtomicBool::new(false)).unwrap();
        assert_eq!((out.run.sim_computed, out.run.reused), (1, 1), "{file}");
        assert_caches_bitwise(&b.root.join("cache"), &d.path().join("cache"));
    }
}
