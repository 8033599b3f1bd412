//! The profile stage of one point: the stored sums of its simulation entry → profiles with
//! errors and the run summary (`profile.parquet`, `summary.toml`).
use super::entry::{file_meta, record, Computed};
use super::RunError;
use crate::cache::{self, Cache, Stage};
use crate::measure::{self, SampleStore};
use crate::store;
use crate::study::plan::Point;
use crate::study::tables;
use crate::table::Table;
use std::path::Path;
use std::time::Instant;

/// Read a sim entry's series.
pub fn read_series(cache: &Cache, sim_key: &str) -> Result<Table, RunError> {
    Ok(store::read_table(
        &cache.entry_dir(Stage::Sim, sim_key).join("series.parquet"),
    )?)
}

/// Compute the profile stage of `point` from its simulation entry into `dir`.
pub(super) fn compute_profile(
    point: &Point,
    sim_key: &str,
    key: &str,
    dir: &Path,
    cache: &Cache,
) -> Result<Computed, RunError> {
    let t0 = Instant::now();
    let label = point.label();
    let spec = &point.spec;
    let sd = cache.entry_dir(Stage::Sim, sim_key);
    let st = store::read_table(&sd.join("samples.parquet"))?;
    let samples = SampleStore::from_table(&st).map_err(|e| RunError::Measure {
        point: label.clone(),
        source: e,
    })?;
    let (_, avg) =
        tables::series_from_table(&read_series(cache, sim_key)?).map_err(RunError::Data)?;
    // The same inputs as the checks of an "auto" averaging (so they report the same errors).
    let (ctx, settings) = crate::study::averaging::profile_inputs(spec);
    let (mut prof, mut summary) = match measure::compute_profiles(&samples, &avg, &ctx, &settings) {
        Ok(x) => x,
        // Valid input (the simulation entry verified), so this fails the same way each time.
        Err(e) => {
            return Err(record(
                cache,
                Stage::Profile,
                key,
                point,
                format!("measurement failed: {e}"),
                t0.elapsed().as_secs_f64(),
            ))
        }
    };
    // χ = T_c/T from the snapshots (a run that stored none, or whose file cannot be read, gets
    // NaN columns and a note saying why).
    let snaps_path = sd.join("snapshots.parquet");
    let snaps = if snaps_path.exists() {
        store::read_table(&snaps_path)
            .map(Some)
            .map_err(|e| e.to_string())
    } else {
        Ok(None)
    };
    let note = measure::profile::add_collisional_temperature(
        &mut prof,
        &mut summary,
        snaps.as_ref().map(Option::as_ref).map_err(Clone::clone),
        ctx.length,
        samples.t_first,
    )
    .map_err(|e| RunError::Measure {
        point: label.clone(),
        source: e,
    })?;
    let notes = prof.metadata.entry("profile.notes".into()).or_default();
    if !notes.is_empty() {
        notes.push('\n');
    }
    notes.push_str(&note);
    file_meta(&mut prof, spec, sim_key, "profile");
    prof.metadata.insert("profile_key".into(), key.into());
    store::write_table(&prof, &dir.join("profile.parquet"))?;
    // TOML, not JSON: the summary may hold NaN (JSON would turn it into null and fail to read back).
    let sj = tables::to_toml(&summary).map_err(RunError::Data)?;
    std::fs::write(dir.join("summary.toml"), sj).map_err(|e| cache::CacheError::Io {
        path: dir.display().to_string(),
        source: e,
    })?;
    Ok((
        t0.elapsed().as_secs_f64(),
        serde_json::json!({ "sim_key": sim_key }),
        crate::study::keys::profile_fingerprint(),
    ))
}
