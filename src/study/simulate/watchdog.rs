//! The crystallisation watchdog of the transient: every [`EVERY`] from [`FROM`] it measures the
//! bulk's order and shear ([`crate::dem::start::order_check`]) and, for `start = "auto"`, restarts
//! a run that is ordered or moves as a plug (docs/starts.md gives the reasons for each setting).
use super::state::{Hook, Schedule};
use super::{steps_of, SimError, SimState};
use crate::dem::{self, start::OrderCheck};
use crate::study::plan::RunSpec;

/// First check [τ]: the loose deposition has collapsed onto the base by then (free fall of
/// 0.8 H takes √(1.6 H/cos θ) ≈ 13 τ at H = 100).
pub const FROM: f64 = 20.0;
/// Time between checks [τ].
pub const EVERY: f64 = 10.0;
/// Consecutive non-fluid checks before acting (one snapshot can fluctuate).
pub const STRIKES: u64 = 2;
/// Restarts allowed before the watchdog only records.
pub const MAX_RECOVERIES: u64 = 3;
/// Bulk |ψ6| above which the bulk counts as ordered: the measurement's threshold too
/// (`dem::order::CRYSTAL_PSI6`, where the measured ranges are).
pub const CRYSTAL_PSI6: f64 = crate::dem::order::CRYSTAL_PSI6;
/// Height of a band of consecutive ordered bins ([`OrderCheck::band`]) that makes the bulk count
/// as ordered even when its mean |ψ6| is below the threshold [σ]: the measurement's plug/crystal
/// span (5σ, `measure::profile`), so that a layer the measurement would flag is caught while the
/// run can still be restarted.
pub const BAND_SPAN: f64 = 5.0;
/// Shear index (v_up − v_low)/|v_up| below which the bulk moves as a plug (a Bagnold profile
/// gives ≈ 0.37–0.46, the two slab means of a plug differ only by noise).
pub const PLUG_SHEAR: f64 = 0.1;
/// Upper-bulk speed below which the pile is at rest [σ/τ].
pub const REST_SPEED: f64 = 0.5;
/// Per restart: factor on the imposed surface speed and on the velocity fluctuations.
pub const SPEED_STEP: f64 = 0.25;
pub const KICK_STEP: f64 = 1.0;

/// The state of the bulk at a watchdog check.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlowState {
    /// Sheared and disordered.
    Fluid,
    /// Bulk |ψ6| above the crystal threshold, or an ordered band of at least [`BAND_SPAN`]
    /// (sliding or jammed).
    Ordered,
    /// Moving without shear between the lower and upper bulk (a sliding solid).
    Plug,
    /// Disordered and not moving (the flow stopped: θ below θ_stop for this depth).
    AtRest,
}

impl FlowState {
    fn code(self) -> u64 {
        match self {
            FlowState::Fluid => 0,
            FlowState::Ordered => 1,
            FlowState::Plug => 2,
            FlowState::AtRest => 3,
        }
    }
    /// Inverse of `code` (checkpoints).
    pub fn from_code(c: u64) -> Option<Self> {
        [
            FlowState::Fluid,
            FlowState::Ordered,
            FlowState::Plug,
            FlowState::AtRest,
        ]
        .into_iter()
        .find(|s| s.code() == c)
    }
    /// Code for checkpoints.
    pub fn to_code(self) -> u64 {
        self.code()
    }
}

/// One detection by the watchdog.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WatchEvent {
    /// Start attempt (0 = the spec's own start) in which it was seen.
    pub attempt: u64,
    pub state: FlowState,
    /// The check that confirmed it (its `t` counts from that attempt's start).
    pub check: OrderCheck,
    /// Whether the attempt was discarded and the run started over.
    pub recovered: bool,
}

/// What the crystallisation watchdog saw and did during the transient. It acts (restarts) only
/// for `start = "auto"`; for the other starts it only records.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct WatchdogRecord {
    pub recovers: bool,
    pub checks: u64,
    /// Consecutive non-fluid checks so far.
    pub strikes: u64,
    /// Current start attempt (number of restarts so far).
    pub attempt: u64,
    /// Simulated time discarded with restarted attempts [τ].
    pub discarded: f64,
    pub events: Vec<WatchEvent>,
    /// The last check and its state.
    pub last: Option<OrderCheck>,
    pub last_state: Option<FlowState>,
    /// Step of the last check in the current attempt (0: none yet).
    #[serde(skip)]
    pub checked_step: u64,
}

/// Classify one check against the crystal threshold `psi6_crystal`.
/// Order first: a crystal that has jammed is the solid branch, not a flow below θ_stop.
pub fn flow_state(c: &OrderCheck, psi6_crystal: f64) -> FlowState {
    if c.psi6 > psi6_crystal || c.band >= BAND_SPAN {
        FlowState::Ordered
    } else if c.vx_up.abs() < REST_SPEED && c.vx_low.abs() < REST_SPEED {
        FlowState::AtRest
    } else if c.shear_index < PLUG_SHEAR {
        FlowState::Plug
    } else {
        FlowState::Fluid
    }
}

impl SimState {
    /// Advance the transient to `target` with watchdog checks every [`EVERY`] from
    /// [`FROM`]. Returns `true` when the watchdog restarted the run (the state is then a
    /// fresh attempt at t = 0 and the caller starts its transient over).
    pub(super) fn advance_watched(
        &mut self,
        spec: &RunSpec,
        target: u64,
        t_end: f64,
        sc: &Schedule,
        hook: &mut Hook<'_>,
    ) -> Result<bool, SimError> {
        let n_every = steps_of(EVERY, sc.dt).max(1);
        let n_from = steps_of(FROM, sc.dt).max(1);
        loop {
            let now = self.sim.steps();
            // A check is due at every multiple of n_every from n_from, made once (`checked_step`
            // is part of the checkpoint, so a run resumed at a check's step makes it exactly once).
            if now >= n_from && now.is_multiple_of(n_every) && self.watch.checked_step != now {
                self.watch.checked_step = now;
                if self.watch_check() {
                    let w = std::mem::take(&mut self.watch);
                    *self = SimState::start_attempt(spec, w)?;
                    self.sim.set_threads(sc.threads)?;
                    return Ok(true);
                }
            }
            if now >= target {
                return Ok(false);
            }
            let next = target.min((now / n_every + 1) * n_every);
            self.advance(next, t_end, sc, hook)?;
        }
    }

    /// One watchdog check; `true` when the run must restart.
    fn watch_check(&mut self) -> bool {
        let c = dem::start::order_check(
            self.sim.time(),
            self.sim.particles(),
            self.sim.scene().length,
        );
        let state = flow_state(&c, CRYSTAL_PSI6);
        let w = &mut self.watch;
        w.checks += 1;
        w.last = Some(c);
        w.last_state = Some(state);
        let bad = matches!(state, FlowState::Ordered | FlowState::Plug);
        w.strikes = if bad { w.strikes + 1 } else { 0 };
        if w.strikes != STRIKES {
            return false;
        }
        let recover = w.recovers && w.attempt < MAX_RECOVERIES;
        w.events.push(WatchEvent {
            attempt: w.attempt,
            state,
            check: c,
            recovered: recover,
        });
        if recover {
            w.discarded += c.t;
            w.attempt += 1;
            w.strikes = 0;
            w.checked_step = 0;
        }
        recover
    }
}
