//! The default clock-bias estimator: the Riccati observer (first stage, global) with the
//! locally optimal filter of [`super::refine`] (second stage) supervised by it.

use super::clock_bias::{ClockBiasFix, ClockBiasObserver, InitialEstimate, Parameterisation};
use super::epoch::{Epoch, ModelError};
use super::refine::{FirstStage, LocalFilter, RefineTuning, RefinedFix};
use crate::persist::persist_struct;

/// First stage (`N = D + 2G` states) plus optional second stage (`M = 2D + 1 + G`), for `G`
/// clock groups.
#[derive(Clone, Debug)]
pub struct SupervisedClockBias<const D: usize, const N: usize, const M: usize> {
    first: ClockBiasObserver<D, N>,
    /// The second stage, with the first stage as it was before the current epoch: kept from
    /// epoch to epoch so that taking it costs no allocation once warm (within a batch: the
    /// session's per-batch copy clones it too).
    second: Option<(LocalFilter<D, M>, ClockBiasObserver<D, N>)>,
}

/// One clock, 3-D.
pub type Supervised3 = SupervisedClockBias<3, 5, 8>;
/// One clock per satellite system (up to five), 3-D.
pub type SupervisedMulti3 = SupervisedClockBias<3, 13, 12>;

impl<const D: usize, const N: usize, const M: usize> SupervisedClockBias<D, N, M> {
    const GROUPS_AGREE: () = assert!(N - D == 2 * (M - 2 * D - 1), "both stages have the same clock groups");
    /// The first stage alone (`refine: None`: the pure paper observer) or with a second stage.
    pub fn new(
        initial: InitialEstimate<D>,
        parameterisation: Parameterisation,
        refine: Option<RefineTuning>,
    ) -> Result<Self, ModelError> {
        let () = Self::GROUPS_AGREE;
        let first = ClockBiasObserver::new(initial, parameterisation)?;
        let second = refine.map(|tuning| (LocalFilter::new(tuning), first.clone()));
        Ok(Self { first, second })
    }

    /// This estimator with room for more clock groups (`W = D + 2G'`, `V = 2D + 1 + G'` states,
    /// `G' ≥ G`): both stages widened with the groups added not opened
    /// (`ClockBiasObserver::widen`, `LocalFilter::widen`), so that it gives, from here, the
    /// fixes of the estimator built with `G'` groups from the start, bit for bit.
    pub fn widen<const W: usize, const V: usize>(&self) -> SupervisedClockBias<D, W, V> {
        SupervisedClockBias {
            first: self.first.widen(),
            second: self.second.as_ref().map(|(second, before)| (second.widen(), before.widen())),
        }
    }

    /// The first stage.
    pub fn first_stage(&self) -> &ClockBiasObserver<D, N> {
        &self.first
    }

    /// The second stage, if configured.
    pub fn second_stage(&self) -> Option<&LocalFilter<D, M>> {
        self.second.as_ref().map(|(second, _)| second)
    }

    /// One epoch through both stages. The first stage's fix always; the second's when it is
    /// engaged (then it is the output).
    ///
    /// When the second stage excludes faulty satellites, the first stage's epoch is redone
    /// without them, so a fault drags neither stage.
    pub fn process(&mut self, epoch: &Epoch<D>) -> Result<(ClockBiasFix<D>, Option<RefinedFix<D>>), ModelError> {
        if let Some((_, before)) = self.second.as_mut() {
            before.clone_from(&self.first);
        }
        let fix = self.first.process(epoch)?;
        let Some((second, before)) = self.second.as_mut() else { return Ok((fix, None)) };
        let count = fix.satellites.len().max(1) as f64;
        let mean = fix.satellites.iter().map(|s| s.residual_m).sum::<f64>() / count;
        let residual_spread_m =
            (fix.satellites.iter().map(|s| (s.residual_m - mean).powi(2)).sum::<f64>() / count).sqrt();
        let first = FirstStage {
            position: fix.position,
            clock_biases_m: self.first.clock_biases_m(),
            position_sigma_m: fix.position_sigma_m,
            residual_spread_m,
        };
        let refined = second.process(epoch, &first)?;
        if let Some(r) = &refined
            && !r.excluded.is_empty()
        {
            let mut kept = epoch.clone();
            kept.satellites = epoch
                .satellites
                .iter()
                .enumerate()
                .filter(|(i, _)| !r.excluded.contains(i))
                .map(|(_, s)| s.clone())
                .collect();
            let mut redo = before.clone();
            // A first stage that cannot take the reduced set (the paper form needs a fixed one)
            // keeps its epoch with every satellite.
            let Ok(mut redone) = redo.process(&kept) else { return Ok((fix, refined)) };
            self.first = redo;
            // Keep the epoch's satellite order in the first stage's report: excluded ones carry
            // their residual against the redone estimate, and their innovation from the first
            // pass (the same prior: both passes start from `before`).
            redone.satellites = epoch
                .satellites
                .iter()
                .map(|s| {
                    let predicted = (redone.position - s.position).norm()
                        + redone.clock_biases_m[s.clock].map_or(redone.clock_bias_m, |(b, _)| b);
                    let kept = redone.satellites.iter().find(|k| k.id == s.id);
                    super::clock_bias::SatelliteResidual {
                        id: s.id.clone(),
                        innovation_m: kept.map_or_else(
                            || fix.satellites.iter().find(|f| f.id == s.id).map_or(0.0, |f| f.innovation_m),
                            |k| k.innovation_m,
                        ),
                        residual_m: kept.map_or(s.range_m - predicted, |k| k.residual_m),
                    }
                })
                .collect();
            return Ok((redone, refined));
        }
        Ok((fix, refined))
    }
}

// Snapshots (`crate::persist`).
persist_struct!([const D: usize, const N: usize, const M: usize] SupervisedClockBias<D, N, M> { first, second });
