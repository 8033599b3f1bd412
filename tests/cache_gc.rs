//! `cache gc --dry-run` lists exactly what `cache gc` then removes, on a cache holding every kind
//! of thing gc knows: complete and corrupt entries, lock files, temporary entry directories,
//! checkpoints and their half-written temporaries, failure records and trash, of kept and unkept
//! keys, and a key another process is computing.
use granstudy::cache::{self, Cache, Meta, Stage};
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::{Path, PathBuf};

fn meta(stage: Stage, key: &str) -> Meta {
    Meta {
        stage,
        key: key.into(),
        spec: serde_json::json!({}),
        granstudy_version: "t".into(),
        fingerprint: "f".into(),
        host: cache::host_name(),
        wall_s: 1.0,
        threads: 1,
        created_unix: cache::now_unix(),
        files: BTreeMap::new(),
        info: serde_json::Value::Null,
        code: None,
    }
}

/// A complete entry of `key`, with its lock file left behind as a run leaves it.
fn entry(c: &Cache, stage: Stage, key: &str) {
    let lock = c.try_lock(stage, key).unwrap().expect("free");
    let tmp = c.begin(&lock).unwrap();
    std::fs::write(tmp.path().join("data.bin"), key.as_bytes()).unwrap();
    c.commit(tmp, meta(stage, key)).unwrap();
}

fn shard(c: &Cache, stage: Stage, key: &str) -> PathBuf {
    c.entry_dir(stage, key).parent().unwrap().to_path_buf()
}

/// Every file and directory under `root`.
fn tree(root: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p.clone());
            }
            out.insert(p);
        }
    }
    out
}

#[test]
fn a_dry_run_lists_exactly_what_gc_removes() {
    let d = tempfile::tempdir().unwrap();
    let c = Cache::new(d.path());
    let k = |s: &str| cache::sha256_parts(&[s]);
    let (kept_sim, kept_prof) = (k("kept sim"), k("kept profile"));
    let (old_sim, old_prof) = (k("old sim"), k("old profile"));
    let (corrupt, busy, orphan) = (k("corrupt"), k("busy"), k("orphan"));
    for (stage, key) in [
        (Stage::Sim, &kept_sim),
        (Stage::Profile, &kept_prof),
        (Stage::Sim, &old_sim),
        (Stage::Profile, &old_prof),
        (Stage::Sim, &corrupt),
        (Stage::Sim, &busy),
    ] {
        entry(&c, stage, key);
    }
    std::fs::write(
        c.entry_dir(Stage::Sim, &corrupt).join("data.bin"),
        "flipped",
    )
    .unwrap();
    // Leftovers beside the entries.
    let sh = |key: &str| shard(&c, Stage::Sim, key);
    std::fs::create_dir_all(sh(&orphan)).unwrap();
    let files = [
        // A kept point's checkpoint stays (a later run resumes from it); its temporary goes.
        (sh(&kept_sim).join(format!("{kept_sim}.ckpt")), false),
        (
            sh(&kept_sim).join(format!("{kept_sim}.ckpt.tmp-999999")),
            true,
        ),
        // A kept point's failure record stays; an unkept one's goes.
        (sh(&kept_sim).join(format!("{kept_sim}.failed.json")), false),
        (sh(&orphan).join(format!("{orphan}.failed.json")), true),
        (sh(&orphan).join(format!("{orphan}.ckpt")), true),
        (sh(&orphan).join(format!("{orphan}.lock")), true),
        (
            sh(&orphan).join(format!(".tmp-{orphan}-999999.failed")),
            true,
        ),
        (sh(&old_sim).join(format!("{old_sim}.ckpt")), true),
        // The busy key is locked below: nothing of it goes.
        (sh(&busy).join(format!("{busy}.ckpt")), false),
    ];
    for (f, _) in &files {
        std::fs::write(f, "x").unwrap();
    }
    let dirs = [
        (sh(&orphan).join(format!(".tmp-{orphan}-999999-0")), true),
        (
            sh(&kept_sim).join(format!(".tmp-{kept_sim}-999999-3")),
            true,
        ),
        (sh(&old_sim).join(format!("{old_sim}.trash-999999")), true),
        (sh(&busy).join(format!(".tmp-{busy}-999999-0")), false),
    ];
    for (dir, _) in &dirs {
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join("part"), "y").unwrap();
    }
    let _held = c.try_lock(Stage::Sim, &busy).unwrap().expect("free");

    let keep: HashSet<(Stage, String)> = [
        (Stage::Sim, kept_sim.clone()),
        (Stage::Profile, kept_prof.clone()),
    ]
    .into_iter()
    .collect();
    let before = tree(d.path());
    let dry: Vec<PathBuf> = c.gc_plan(&keep).into_iter().map(|i| i.path).collect();
    assert_eq!(tree(d.path()), before, "a dry run changes nothing");
    let removed: Vec<PathBuf> = c.gc(&keep).unwrap().into_iter().map(|i| i.path).collect();
    assert_eq!(
        removed, dry,
        "gc removed what the dry run listed, in its order"
    );
    let after = tree(d.path());

    // What vanished is exactly the listed paths and what lies inside them.
    let gone: BTreeSet<PathBuf> = before.difference(&after).cloned().collect();
    let listed: BTreeSet<PathBuf> = dry.iter().cloned().collect();
    for g in &gone {
        assert!(
            listed.iter().any(|l| g.starts_with(l)),
            "{} removed but not listed",
            g.display()
        );
    }
    for l in &listed {
        assert!(gone.contains(l), "{} listed but still there", l.display());
    }
    // Nothing new appeared (taking an entry's lock to remove it creates no lasting file).
    let new: Vec<_> = after.difference(&before).collect();
    assert!(new.is_empty(), "{new:?}");

    // The expected items, one by one.
    let mut expect: BTreeSet<PathBuf> = [
        c.entry_dir(Stage::Sim, &old_sim),
        c.entry_dir(Stage::Profile, &old_prof),
        c.entry_dir(Stage::Sim, &corrupt),
    ]
    .into_iter()
    .collect();
    for (stage, key) in [
        (Stage::Sim, &old_sim),
        (Stage::Profile, &old_prof),
        (Stage::Sim, &corrupt),
    ] {
        expect.insert(shard(&c, stage, key).join(format!("{key}.lock")));
    }
    expect.extend(files.iter().filter(|(_, g)| *g).map(|(f, _)| f.clone()));
    expect.extend(dirs.iter().filter(|(_, g)| *g).map(|(f, _)| f.clone()));
    assert_eq!(listed, expect);
    // Kept: the study's entries and lock files, the kept checkpoint and record, the busy key.
    for p in [
        c.entry_dir(Stage::Sim, &kept_sim),
        c.entry_dir(Stage::Profile, &kept_prof),
        c.entry_dir(Stage::Sim, &busy),
        sh(&kept_sim).join(format!("{kept_sim}.lock")),
        sh(&busy).join(format!("{busy}.lock")),
    ] {
        assert!(p.exists(), "{} kept", p.display());
    }
    for (f, g) in files.iter().chain(&dirs) {
        assert_eq!(f.exists(), !g, "{}", f.display());
    }
    // A second gc finds nothing more.
    assert!(c.gc_plan(&keep).is_empty(), "{:?}", c.gc_plan(&keep));
}

/// Names in a shard that are not keys, with non-ASCII characters, do not panic `gc`, its dry
/// run or `verify` (probe of session 15: "end byte index 2 is not a char boundary"), and a kept
/// entry beside them stays.
#[test]
fn stray_non_ascii_names_in_a_shard_do_not_panic_gc_or_verify() {
    let d = tempfile::tempdir().unwrap();
    let c = Cache::new(d.path());
    let kept = cache::sha256_parts(&["kept"]);
    entry(&c, Stage::Sim, &kept);
    let sh = shard(&c, Stage::Sim, &kept);
    std::fs::create_dir_all(sh.join("aéééé")).unwrap();
    std::fs::write(sh.join("aé.lock"), "x").unwrap();
    std::fs::write(sh.join("é"), "x").unwrap();
    let keep: HashSet<(Stage, String)> = [(Stage::Sim, kept.clone())].into_iter().collect();
    let dry = c.gc_plan(&keep);
    let _ = c.verify_all();
    let removed = c.gc(&keep).unwrap();
    assert_eq!(
        removed.iter().map(|i| &i.path).collect::<Vec<_>>(),
        dry.iter().map(|i| &i.path).collect::<Vec<_>>()
    );
    assert!(
        c.entry_dir(Stage::Sim, &kept).is_dir(),
        "the kept entry stays"
    );
}

/// A file where an entry directory belongs is a corrupt entry: `verify` counts it, `gc` of an
/// unkept key removes it once, and removing it under its lock (what a re-run does before it
/// recomputes) works (probe of session 15: verify said "0 corrupt", and the first run failed
/// with "<key>.trash-PID: Not a directory").
#[test]
fn a_file_in_place_of_an_entry_is_corrupt_and_removable() {
    let d = tempfile::tempdir().unwrap();
    let c = Cache::new(d.path());
    let (kept, old) = (
        cache::sha256_parts(&["kept"]),
        cache::sha256_parts(&["old"]),
    );
    for k in [&kept, &old] {
        let p = c.entry_dir(Stage::Sim, k);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, "not a directory").unwrap();
    }
    let bad = c.verify_all();
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(matches!(
        c.lookup(Stage::Sim, &kept),
        cache::Lookup::Corrupt(_)
    ));
    let keep: HashSet<(Stage, String)> = [(Stage::Sim, kept.clone())].into_iter().collect();
    let dry: Vec<PathBuf> = c.gc_plan(&keep).into_iter().map(|i| i.path).collect();
    assert_eq!(dry, vec![c.entry_dir(Stage::Sim, &old)], "listed once");
    let removed: Vec<PathBuf> = c.gc(&keep).unwrap().into_iter().map(|i| i.path).collect();
    assert_eq!(removed, dry);
    assert!(!c.entry_dir(Stage::Sim, &old).exists());
    let lock = c.try_lock(Stage::Sim, &kept).unwrap().expect("free");
    c.remove(&lock)
        .expect("a file in place of the entry is removed");
    assert!(!c.entry_dir(Stage::Sim, &kept).exists());
}
