//! Cache keys of a run's stages: which code set and which part of the spec feed each key.
//!
//! Key of the simulation stage = sha256(canonical sim part of the RunSpec ‖ SIM fingerprint); key
//! of the profile stage = sha256(sim key ‖ canonical `[measure]` settings ‖ PROFILE fingerprint).
//! The rule (which files feed which set) is in docs/pipeline.md and docs/architecture.md.
use super::manifest::{Average, Transient};
use super::RunSpec;
use crate::cache::{self, sha256_parts, PROFILE_CODE_SET, PROFILE_FORMAT, SIM_FORMAT};

/// The code set of the simulation stage of `spec` (build.rs `STAGES`): the engine, sampler and
/// `study/simulate/`; for an `"auto"` transient also `measure/steady.rs` and
/// `measure/blocks.rs`, which decide where the transient ends (a fixed-transient run must not be
/// recomputed when they change).
/// An `"auto"` averaging stops on the profile stage's errors: its set also holds `src/measure/**`
/// and `study/averaging.rs` (`SIM_TARGET`).
pub fn sim_code_set(spec: &RunSpec) -> &'static str {
    if spec.run.average == Average::Auto {
        "SIM_TARGET"
    } else if spec.run.transient == Transient::Auto {
        "SIM_AUTO"
    } else {
        "SIM"
    }
}

/// Fingerprint of the simulation stage of `spec`.
pub fn sim_fingerprint(spec: &RunSpec) -> String {
    fingerprint(sim_code_set(spec), SIM_FORMAT)
}

/// Fingerprint of the profile stage.
pub fn profile_fingerprint() -> String {
    fingerprint(PROFILE_CODE_SET, PROFILE_FORMAT)
}

/// [`cache::code_fingerprint`], remembered per thread (a plan keys every point twice), and
/// recomputed when the test salt of the environment changes.
fn fingerprint(code_set: &'static str, format: &'static str) -> String {
    type Memo = Vec<(
        &'static str,
        &'static str,
        Option<std::ffi::OsString>,
        String,
    )>;
    thread_local! {
        static MEMO: std::cell::RefCell<Memo> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let salt = std::env::var_os("GRANSTUDY_FINGERPRINT_SALT");
    MEMO.with(|m| {
        let mut m = m.borrow_mut();
        if let Some((.., fp)) = m
            .iter()
            .find(|(c, f, s, _)| *c == code_set && *f == format && *s == salt)
        {
            return fp.clone();
        }
        let fp = cache::code_fingerprint(code_set, format);
        m.push((code_set, format, salt, fp.clone()));
        fp
    })
}

/// Simulation-stage key of a spec. An `"auto"` averaging stops where the errors measured with the
/// `[measure]` settings meet the targets, so its key holds those settings too.
pub fn sim_key(spec: &RunSpec) -> String {
    if spec.run.average == Average::Auto {
        return sha256_parts(&[
            &spec.sim_json(),
            &spec.profile_json(),
            &sim_fingerprint(spec),
        ]);
    }
    sha256_parts(&[&spec.sim_json(), &sim_fingerprint(spec)])
}

/// Profile-stage key of a spec whose simulation key is `sim_key`.
pub fn profile_key(sim_key: &str, spec: &RunSpec) -> String {
    sha256_parts(&[sim_key, &spec.profile_json(), &profile_fingerprint()])
}
