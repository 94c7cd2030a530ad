//! The persistent state of the stochastic models, kept by particle id, and its
//! checkpoint.

use super::*;

/// Persistent state of the lateral models, one [`ParticleState`] per
/// particle, kept in the DEM's particle order and re-aligned by id.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LateralState {
    ids: Vec<u64>,
    states: Vec<ParticleState>,
}

impl LateralState {
    /// Re-aligns with the particle ids `ids` (kept by id; new ids start fresh).
    pub fn align(&mut self, ids: &[u64]) {
        if ids == self.ids.as_slice() {
            return;
        }
        let old: std::collections::HashMap<u64, ParticleState> = self
            .ids
            .iter()
            .copied()
            .zip(self.states.iter().copied())
            .collect();
        self.states = ids
            .iter()
            .map(|id| old.get(id).copied().unwrap_or_default())
            .collect();
        self.ids = ids.to_vec();
    }

    /// The state of particle index `i` (after [`LateralState::align`]).
    pub fn get_mut(&mut self, i: usize) -> &mut ParticleState {
        &mut self.states[i]
    }

    /// Particle ids the state is aligned with.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// Per-particle states, in the order of [`LateralState::ids`].
    pub fn states(&self) -> &[ParticleState] {
        &self.states
    }
}

impl Checkpoint for LateralState {
    type Error = BytesError;

    /// Layout: tag `LATS`, the ids (`u64s`), then per particle `started`
    /// (bool), `eddy` (u64), `eddy_end` (f64), `phase` (f64).
    fn save(&self, w: &mut ByteWriter) {
        w.tag(b"LATS");
        w.u64s(&self.ids);
        for s in &self.states {
            w.bool(s.started);
            w.u64(s.eddy);
            w.f64(s.eddy_end);
            w.f64(s.phase);
        }
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), BytesError> {
        r.expect_tag(b"LATS", "lateral model state")?;
        let ids = r.u64s("lateral state ids")?;
        let mut states = Vec::with_capacity(ids.len());
        for _ in 0..ids.len() {
            states.push(ParticleState {
                started: r.bool("lateral state started")?,
                eddy: r.u64("lateral state eddy")?,
                eddy_end: r.f64("lateral state eddy end")?,
                phase: r.f64("lateral state phase")?,
            });
        }
        self.ids = ids;
        self.states = states;
        Ok(())
    }
}
