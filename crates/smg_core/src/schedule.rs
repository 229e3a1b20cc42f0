//! The dual-frequency planning loop (paper section 3.5): when to run the fast local policy, when to re-localize
//! and re-plan on the graph, and which node to believe in between.
//!
//! The agent calls [`Scheduler::tick`] once per simulator step. A local step is due every `t_local` ticks; a
//! global update (re-localization + A*) is due every `t_global` local steps, at the first tick, after a
//! confidence report below `confidence_threshold`, or after a blocked edge is reported. [`Scheduler::select`]
//! ends a global update: it applies hysteresis to the retrieval candidates and restarts the count.
//!
//! Hysteresis keeps the current node unless it is missing from the candidates or another candidate beats its
//! score by more than `hysteresis`; without it, an agent standing between two similar nodes would flip between
//! them at every update (a complaint about topological-map navigation, visualnav-transformer issue 19).

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::invalid;

/// Scheduler parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScheduleConfig {
    /// Local steps between two periodic global updates, `T_g` (default 10).
    pub t_global: u32,
    /// Simulator steps between two local-policy steps, `T_l` (default 1: every step).
    pub t_local: u32,
    /// Retrieval score below which the agent re-localizes at once (default 0.3).
    pub confidence_threshold: f32,
    /// Score margin a new node must beat the current one by to replace it (default 0.05).
    pub hysteresis: f32,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self { t_global: 10, t_local: 1, confidence_threshold: 0.3, hysteresis: 0.05 }
    }
}

impl ScheduleConfig {
    pub fn validate(&self) -> Result<()> {
        if self.t_global == 0 {
            return Err(invalid!("t_global must be at least 1 local step, got 0"));
        }
        if self.t_local == 0 {
            return Err(invalid!("t_local must be at least 1 step, got 0"));
        }
        if !self.confidence_threshold.is_finite() {
            return Err(invalid!("confidence_threshold must be finite, got {}", self.confidence_threshold));
        }
        if !(self.hysteresis.is_finite() && self.hysteresis >= 0.0) {
            return Err(invalid!("hysteresis must be a finite margin >= 0, got {}", self.hysteresis));
        }
        Ok(())
    }
}

/// Why a global update is due, most urgent first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    /// An edge on the path was reported blocked.
    Blocked,
    /// A confidence report fell below the threshold.
    LowConfidence,
    /// No node has been selected yet.
    Start,
    /// `t_global` local steps have passed since the last update.
    Periodic,
}

impl Reason {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Blocked => "blocked",
            Self::LowConfidence => "low_confidence",
            Self::Start => "start",
            Self::Periodic => "periodic",
        }
    }
}

/// What one tick asks of the agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Run the local policy this step.
    pub local: bool,
    /// Re-localize and re-plan this step, and why.
    pub global: Option<Reason>,
}

#[derive(Debug, Clone)]
pub struct Scheduler {
    config: ScheduleConfig,
    steps: u64,
    local_steps_since_global: u32,
    pending: Option<Reason>,
    current: Option<u32>,
    confidence: Option<f32>,
}

impl Scheduler {
    pub fn new(config: ScheduleConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { config, steps: 0, local_steps_since_global: 0, pending: None, current: None, confidence: None })
    }

    pub fn config(&self) -> &ScheduleConfig {
        &self.config
    }
    /// The node selected by the last global update.
    pub fn current(&self) -> Option<u32> {
        self.current
    }
    /// The score of the current node at its selection or last confidence report.
    pub fn confidence(&self) -> Option<f32> {
        self.confidence
    }
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Forgets everything but the configuration (a new episode).
    pub fn reset(&mut self) {
        self.steps = 0;
        self.local_steps_since_global = 0;
        self.pending = None;
        self.current = None;
        self.confidence = None;
    }

    /// Advances one simulator step. The global update reported stays due until [`Scheduler::select`] is called.
    pub fn tick(&mut self) -> Tick {
        let local = self.steps % self.config.t_local as u64 == 0;
        self.steps += 1;
        if local {
            self.local_steps_since_global = self.local_steps_since_global.saturating_add(1);
        }
        let periodic = (self.local_steps_since_global >= self.config.t_global).then_some(Reason::Periodic);
        let start = self.current.is_none().then_some(Reason::Start);
        let global = [self.pending, start, periodic].into_iter().flatten().min();
        Tick { local, global }
    }

    /// A confidence estimate of the current localization; below the threshold it makes a global update due.
    pub fn report_confidence(&mut self, score: f32) -> Result<()> {
        if !score.is_finite() {
            return Err(invalid!("confidence must be finite, got {score}"));
        }
        self.confidence = Some(score);
        if score < self.config.confidence_threshold {
            self.raise(Reason::LowConfidence);
        }
        Ok(())
    }

    /// An edge of the current path turned out blocked: a global update is due at the next tick.
    pub fn report_blocked(&mut self) {
        self.raise(Reason::Blocked);
    }

    fn raise(&mut self, reason: Reason) {
        self.pending = Some(self.pending.map_or(reason, |p| p.min(reason)));
    }

    /// Ends a global update: picks the node from retrieval candidates with hysteresis, clears the pending reason
    /// and restarts the periodic count. Returns the node kept or chosen.
    pub fn select(&mut self, candidates: &[u32], scores: &[f32]) -> Result<u32> {
        if candidates.is_empty() {
            return Err(invalid!("select needs at least one candidate, got none"));
        }
        if candidates.len() != scores.len() {
            return Err(invalid!(
                "select got {} candidates but {} scores; expected one score per candidate",
                candidates.len(),
                scores.len()
            ));
        }
        if let Some(bad) = scores.iter().find(|s| !s.is_finite()) {
            return Err(invalid!("scores must be finite, got {bad}"));
        }
        // Best candidate; ties go to the earlier one (retrieval lists them best first).
        let mut best = 0;
        for i in 1..scores.len() {
            if scores[i] > scores[best] {
                best = i;
            }
        }
        let current = self.current.and_then(|c| candidates.iter().position(|&x| x == c));
        let chosen = match current {
            Some(i) if scores[best] <= scores[i] + self.config.hysteresis => i,
            _ => best,
        };
        self.current = Some(candidates[chosen]);
        self.confidence = Some(scores[chosen]);
        self.pending = None;
        self.local_steps_since_global = 0;
        Ok(candidates[chosen])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scheduler(t_global: u32, t_local: u32) -> Scheduler {
        Scheduler::new(ScheduleConfig { t_global, t_local, ..Default::default() }).unwrap()
    }

    #[test]
    fn first_tick_then_every_t_global_local_steps() {
        let mut s = scheduler(3, 2);
        assert_eq!(s.tick(), Tick { local: true, global: Some(Reason::Start) });
        s.select(&[4], &[0.9]).unwrap();
        let ticks: Vec<Tick> = (0..6).map(|_| s.tick()).collect();
        assert_eq!(ticks.iter().map(|t| t.local).collect::<Vec<_>>(), [false, true, false, true, false, true]);
        // The third local step after the update is the next update: every t_global local steps.
        assert!(ticks[..5].iter().all(|t| t.global.is_none()), "{ticks:?}");
        assert_eq!(ticks[5].global, Some(Reason::Periodic));
        assert_eq!(s.tick().global, Some(Reason::Periodic)); // stays due until select
    }

    #[test]
    fn hysteresis_keeps_the_current_node() {
        let mut s = scheduler(10, 1);
        s.tick();
        assert_eq!(s.select(&[1, 2], &[0.80, 0.79]).unwrap(), 1);
        assert_eq!(s.select(&[2, 1], &[0.83, 0.80]).unwrap(), 1); // 0.03 < margin 0.05
        assert_eq!(s.select(&[2, 1], &[0.90, 0.80]).unwrap(), 2); // beaten by 0.10
        assert_eq!(s.select(&[5, 6], &[0.50, 0.60]).unwrap(), 6); // current not among candidates
    }

    #[test]
    fn blocked_outranks_low_confidence_and_select_clears() {
        let mut s = scheduler(10, 1);
        s.tick();
        s.select(&[0], &[0.9]).unwrap();
        s.report_confidence(0.1).unwrap();
        s.report_blocked();
        assert_eq!(s.tick().global, Some(Reason::Blocked));
        s.select(&[0], &[0.9]).unwrap();
        assert_eq!(s.tick().global, None);
        assert!(s.select(&[0, 1], &[0.5]).is_err());
        assert!(Scheduler::new(ScheduleConfig { t_global: 0, ..Default::default() }).is_err());
    }
}
