//! The host's half of the Cortex-M firmware check (`crates/pm-core/embedded`,
//! docs/embedded.md): the recorded input sequence the firmware replays, its
//! file layout, and the host's commands for the same inputs.
//!
//! ## The inputs
//! The paper's simulation (pm-sim's `paper_scenario` on the `ideal` preset,
//! default gains, eq 44), the first [`STEPS`] samples at 1 ms, once per
//! controller: what the sensors delivered at each sample. The ideal preset's
//! sensors are exact and the controllers take `X` from forward kinematics,
//! so the measurement is the true lengths and rates and limb 4's force, and
//! replaying it reproduces the run's commands bit for bit ([`record`]
//! checks this).
//!
//! ## File layout (`data/<controller>.bin`)
//! Per sample, [`VALUES`] little-endian `f64`: the lengths `d_1 … d_4` (m),
//! the rates `ḋ_1 … ḋ_4` (m/s), limb 4's force (N). No header; the firmware
//! reads the same layout (its `measurement`).

use pm_core::control::hybrid::HybridMode;
use pm_core::control::hybrid::{Fault, HybridConfig, HybridController, Measurement};
use pm_core::trajectory::paper_trajectory;
use pm_core::{JointVector, Params, Real};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario, run};

/// Samples per controller.
pub const STEPS: usize = 1000;
/// `f64` values per sample (module docs).
pub const VALUES: usize = 9;

/// The two controllers the firmware runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// The paper's proposal, [`HybridConfig::proposed`] (BP-network PID).
    Proposed,
    /// The baseline, [`HybridConfig::conventional`] (joint PID).
    Conventional,
}

impl Controller {
    /// Both, in the firmware's order.
    pub const ALL: [Self; 2] = [Self::Proposed, Self::Conventional];

    /// The name the firmware prints and the input file's stem.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Proposed => "proposed",
            Self::Conventional => "conventional",
        }
    }

    /// The configuration the firmware builds: the default design with the
    /// paper's parameters.
    ///
    /// # Errors
    /// As [`HybridConfig::proposed`].
    pub fn config(self) -> Result<HybridConfig, pm_core::control::ControlError> {
        let params = Params::paper();
        match self {
            Self::Proposed => HybridConfig::proposed(params),
            Self::Conventional => HybridConfig::conventional(params),
        }
    }

    /// pm-sim's controller of the same kind.
    const fn kind(self) -> ControllerKind {
        match self {
            Self::Proposed => ControllerKind::BpNetwork,
            Self::Conventional => ControllerKind::Pid,
        }
    }
}

/// The first [`STEPS`] measurements of the paper run with `controller`
/// (module docs).
///
/// # Errors
/// A message if the run cannot be set up, stops early, runs with another
/// configuration than [`Controller::config`], or if replaying the
/// measurements ([`replay`]) does not reproduce its commands bit for bit.
pub fn record(controller: Controller) -> Result<Vec<Measurement>, String> {
    let mut scenario = paper_scenario(
        controller.kind(),
        HybridMode::WrenchConsistent,
        Preset::Ideal,
        GainSet::Default,
        Params::paper(),
        0,
    )
    .map_err(|e| e.to_string())?;
    let config = controller.config().map_err(|e| e.to_string())?;
    if scenario.controller != config {
        return Err(format!(
            "the paper scenario's {} controller is not Controller::config",
            controller.name()
        ));
    }
    scenario.duration = STEPS as Real * config.sample_time;
    let result = run(&scenario, |_| {}).map_err(|e| e.to_string())?;
    if let Some(stop) = result.stopped {
        return Err(stop.to_string());
    }
    let measurements: Vec<Measurement> = result
        .samples
        .iter()
        .map(|s| Measurement {
            lengths: s.lengths,
            rates: s.rates,
            force: s.measured_force,
            vision: None,
        })
        .collect();
    let replayed = replay(&config, &measurements).map_err(|e| e.to_string())?;
    let same = replayed.len() == STEPS
        && replayed.iter().zip(&result.samples).all(
            |(r, s)| matches!(r, Ok(f) if f.map(Real::to_bits) == s.command.map(Real::to_bits)),
        );
    if same {
        Ok(measurements)
    } else {
        Err(format!(
            "replaying the {} run's measurements does not give its commands",
            controller.name()
        ))
    }
}

/// The commands `Γ` (N) of a fresh controller built from `config` for each
/// measurement, the reference at sample `k` being `paper_trajectory(k T_s)`
/// (as the firmware and pm-sim's run do): what the firmware must print.
///
/// # Errors
/// [`pm_core::control::ControlError`] if `config` is invalid; a sample's
/// fault is its entry's `Err`.
pub fn replay(
    config: &HybridConfig,
    measurements: &[Measurement],
) -> Result<Vec<Result<JointVector, Fault>>, pm_core::control::ControlError> {
    let mut controller = HybridController::new(*config)?;
    let ts = config.sample_time;
    Ok(measurements
        .iter()
        .enumerate()
        .map(|(k, m)| {
            controller
                .step(m, &paper_trajectory(k as Real * ts))
                .map(|c| c.forces)
        })
        .collect())
}

/// The file bytes of `measurements` (module docs).
#[must_use]
pub fn encode(measurements: &[Measurement]) -> Vec<u8> {
    measurements
        .iter()
        .flat_map(|m| m.lengths.iter().chain(m.rates.iter()).chain([&m.force]))
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

/// The measurements in file `bytes` (module docs).
///
/// # Errors
/// A message if the length is not a whole number of samples.
pub fn decode(bytes: &[u8]) -> Result<Vec<Measurement>, String> {
    let sample = VALUES * 8;
    if !bytes.len().is_multiple_of(sample) {
        return Err(format!(
            "{} bytes is not a whole number of {sample}-byte samples",
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(sample)
        .map(|s| {
            let v: Vec<Real> = s
                .chunks_exact(8)
                .map(|b| Real::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                .collect();
            Measurement {
                lengths: JointVector::new(v[0], v[1], v[2], v[3]),
                rates: JointVector::new(v[4], v[5], v[6], v[7]),
                force: v[8],
                vision: None,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `decode ∘ encode` is the identity, bit for bit.
    #[test]
    fn decode_inverts_encode() {
        let m = Measurement {
            lengths: JointVector::new(0.7, -0.0, 1e-300, Real::MAX),
            rates: JointVector::new(1.5, -2.25, 0.1, -0.3),
            force: 123.456,
            vision: None,
        };
        let bytes = encode(&[m, m]);
        assert_eq!(bytes.len(), 2 * VALUES * 8);
        let back = decode(&bytes).expect("whole samples");
        assert_eq!(back.len(), 2);
        for b in back {
            assert_eq!(b.lengths.map(Real::to_bits), m.lengths.map(Real::to_bits));
            assert_eq!(b.rates.map(Real::to_bits), m.rates.map(Real::to_bits));
            assert_eq!(b.force.to_bits(), m.force.to_bits());
        }
        assert!(decode(&bytes[1..]).is_err());
    }
}
