//! Which cache entries the studies keep, for `granstudy cache gc`: the simulation and profile
//! keys of every point of the given manifests at the current code, and, for a point not yet
//! computed that averages to error targets, every cached run of its family it could extend
//! (losing one would restart its averaging from t = 0). The cache removes the rest
//! ([`crate::cache::Cache::gc`]); it knows keys, not studies.
use super::keys;
use super::manifest::ManifestError;
use super::plan::Plan;
use super::targets;
use crate::cache::{Cache, CacheError, GcItem, Stage};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Errors of `cache gc`.
#[derive(Debug, thiserror::Error)]
pub enum GcError {
    #[error("cache gc: no manifest given and none in studies/: refusing to remove everything")]
    NoManifest,
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    #[error(transparent)]
    Cache(#[from] CacheError),
}

/// What `cache gc` removed (or, in a dry run, would remove).
#[derive(Debug, Clone)]
pub struct GcOutcome {
    pub items: Vec<GcItem>,
    pub bytes: u64,
    /// The manifests whose points were kept.
    pub manifests: Vec<PathBuf>,
}

/// The manifests `cache gc` keeps by default: every file `*.toml` (any case) in `dir` that is
/// not hidden, sorted (`BASE.TOML` was skipped, and its entries removed, while `.x.toml` was
/// read: probe of session 16).
pub fn default_manifests(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| {
                    let visible = p
                        .file_name()
                        .is_some_and(|n| !n.to_string_lossy().starts_with('.'));
                    let toml = p
                        .extension()
                        .is_some_and(|x| x.eq_ignore_ascii_case("toml"));
                    visible && toml && p.is_file()
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The (stage, key) of every entry the points of `plans` use at the current code, and the
/// cached runs a point not yet computed would extend ([`targets::extension_sources`]).
pub fn kept_keys(plans: &[Plan], cache: &Cache) -> HashSet<(Stage, String)> {
    let entries = targets::sim_entries(cache);
    let complete: HashSet<&str> = entries.iter().map(|(k, _)| k.as_str()).collect();
    let mut keep = HashSet::new();
    for plan in plans {
        for p in &plan.points {
            let sk = keys::sim_key(&p.spec);
            if !complete.contains(sk.as_str()) {
                for src in targets::extension_sources(&p.spec, &sk, &entries) {
                    keep.insert((Stage::Sim, src));
                }
            }
            keep.insert((Stage::Profile, keys::profile_key(&sk, &p.spec)));
            keep.insert((Stage::Sim, sk));
        }
    }
    keep
}

/// `cache gc [--dry-run] [manifests…]`: remove (`dry_run`: only list) what no point of the
/// manifests (default: `studies/*.toml`) uses, plus leftovers of crashed runs. A dry run lists
/// exactly what a real gc removes ([`Cache::gc_plan`]).
pub fn collect(cache: &Cache, manifests: &[PathBuf], dry_run: bool) -> Result<GcOutcome, GcError> {
    let manifests = if manifests.is_empty() {
        default_manifests(Path::new("studies"))
    } else {
        manifests.to_vec()
    };
    if manifests.is_empty() {
        return Err(GcError::NoManifest);
    }
    let plans = manifests
        .iter()
        .map(|m| Plan::load(m))
        .collect::<Result<Vec<_>, _>>()?;
    let keep = kept_keys(&plans, cache);
    let items = if dry_run {
        cache.gc_plan(&keep)
    } else {
        cache.gc(&keep)?
    };
    Ok(GcOutcome {
        bytes: items.iter().map(|i| i.bytes).sum(),
        items,
        manifests,
    })
}
