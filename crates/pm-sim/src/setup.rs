//! The controller and plant options of `pm-sim paper` as functions, so that
//! every front end that offers them (the CLI, `pmech.simulate_paper`, the
//! daemon's `[controller]`) decides them in one place and in one order.
//!
//! ## The controller ([`configure_controller`])
//! On the configuration [`crate::scenario::paper_scenario`] built, in this
//! order:
//! 1. `params`: the controller's model from a params file
//!    ([`ParamsFile::params`]); the adaptive law's start values become
//!    the file's model and friction table (its default design);
//! 2. `bandwidth`: the default gains re-designed at ω
//!    ([`HybridConfig::with_bandwidth`]; refused with the paper's gains);
//!    without it, the default gains re-designed at
//!    [`HybridConfig::default_bandwidth`] if the configuration's sample time
//!    (set before) lowers it (`ω T_s ≤ 0.2`: 40 rad/s at 200 Hz);
//! 3. `observer_bandwidth`: the disturbance observer's `ω_o` (it runs only
//!    if the compensations include the observer);
//! 4. `compensate` (default [`Compensations::default_for`] the preset) with
//!    the drive model `drive` (default [`Preset::drive_model`]) and the
//!    params file's `[[friction]]` table
//!    ([`ParamsFile::known_friction`]), through
//!    [`configure_compensation`]; the paper's gains run without
//!    compensation, so asking for any with them is refused.
//!
//! [`compensations_in`] reads back which compensations a configuration runs
//! (friction only if the controller knows a friction table).
//!
//! ## The plant ([`scale_plant_friction`])
//! `friction_scale`: the plant's viscous and Coulomb friction times a
//! factor ≥ 0 (the controller's params file keeps its own).

use crate::params_file::ParamsFile;
use crate::plant::PlantConfig;
use crate::scenario::{Compensations, GainSet, Preset, configure_compensation};
use pm_core::Real;
use pm_core::control::ControlError;
use pm_core::control::adaptive::AdaptiveConfig;
use pm_core::control::drive::DriveModel;
use pm_core::control::gains::DEFAULT_BANDWIDTH;
use pm_core::control::hybrid::{HybridConfig, PositionLaw};
use pm_core::control::observer::ObserverConfig;

/// The controller options of `pm-sim paper` (module docs); `None` keeps
/// the scenario's choice.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControllerOptions<'a> {
    /// The controller's params file (model and `[[friction]]` table), read.
    pub params: Option<&'a ParamsFile>,
    /// Closed-loop bandwidth ω of the default gain design (rad/s).
    pub bandwidth: Option<Real>,
    /// Disturbance observer bandwidth `ω_o` (rad/s).
    pub observer_bandwidth: Option<Real>,
    /// Which compensations run; `None`: the preset's default.
    pub compensate: Option<Compensations>,
    /// The controller's model of its drives; `None`: the preset's.
    pub drive: Option<DriveModel>,
}

/// Why the options give no configuration.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// `bandwidth` with the paper's gains, which have no design to redo.
    #[error("bandwidth: a knob of the default gain design, not of the paper's gains")]
    BandwidthWithPaperGains,
    /// The gain design failed at this bandwidth (rad/s).
    #[error("bandwidth {0}: {1}")]
    Bandwidth(Real, ControlError),
    /// `compensate` asks for compensation with the paper's gains.
    #[error("compensate: the paper's gains run without compensation")]
    CompensateWithPaperGains,
    /// `friction_scale` is not a finite factor ≥ 0.
    #[error("friction scale {0}: not a finite factor ≥ 0")]
    FrictionScale(Real),
}

/// `config` (of [`crate::scenario::paper_scenario`] for `preset` and
/// `gains`) with `options` applied (module docs).
///
/// # Errors
/// [`SetupError`]: bandwidth or compensation with the paper's gains, or a
/// gain design that fails. Ranges the controller checks itself (a
/// non-positive observer bandwidth) fail when it is built.
pub fn configure_controller(
    mut config: HybridConfig,
    preset: Preset,
    gains: GainSet,
    options: &ControllerOptions<'_>,
) -> Result<HybridConfig, SetupError> {
    if let Some(file) = options.params {
        config.params = file.params;
        // The adaptive law starts from the file's model and friction table.
        if let PositionLaw::Adaptive(law) = &mut config.position {
            *law = AdaptiveConfig::design(&file.params, &file.friction, DEFAULT_BANDWIDTH)
                .map_err(|e| SetupError::Bandwidth(DEFAULT_BANDWIDTH, e))?;
        }
    }
    if let Some(omega) = options.bandwidth {
        if gains == GainSet::Paper {
            return Err(SetupError::BandwidthWithPaperGains);
        }
        config = config
            .with_bandwidth(omega)
            .map_err(|e| SetupError::Bandwidth(omega, e))?;
    } else if gains == GainSet::Default {
        let omega = config.default_bandwidth();
        let at_1_ms = HybridConfig {
            sample_time: pm_core::control::hybrid::DEFAULT_SAMPLE_TIME,
            ..config
        }
        .default_bandwidth();
        if omega < at_1_ms {
            config = config
                .with_bandwidth(omega)
                .map_err(|e| SetupError::Bandwidth(omega, e))?;
        }
    }
    if let Some(w) = options.observer_bandwidth {
        config.observer = Some(ObserverConfig::new(w));
    }
    match gains {
        GainSet::Default => Ok(configure_compensation(
            config,
            options.drive.unwrap_or(preset.drive_model()),
            options.params.and_then(ParamsFile::known_friction),
            options
                .compensate
                .unwrap_or(Compensations::default_for(preset)),
        )),
        GainSet::Paper if options.compensate.is_some_and(|c| c != Compensations::NONE) => {
            Err(SetupError::CompensateWithPaperGains)
        }
        GainSet::Paper => Ok(config),
    }
}

/// The compensations `config` runs: friction if it has a friction
/// feed-forward, lag and delay if they are on, the observer if it has one.
#[must_use]
pub fn compensations_in(config: &HybridConfig) -> Compensations {
    Compensations {
        friction: config.friction.is_some(),
        lag: config.lag_compensation,
        delay: config.delay_compensation,
        observer: config.observer.is_some(),
    }
}

/// The plant's viscous and Coulomb friction times `factor` (module docs).
///
/// # Errors
/// [`SetupError::FrictionScale`] for a factor that is negative or not
/// finite.
pub fn scale_plant_friction(plant: &mut PlantConfig, factor: Real) -> Result<(), SetupError> {
    if !(factor.is_finite() && factor >= 0.0) {
        return Err(SetupError::FrictionScale(factor));
    }
    plant.friction = plant.friction.scaled(factor);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{ControllerKind, paper_scenario};
    use pm_core::Params;
    use pm_core::control::hybrid::HybridMode;
    use pm_core::friction::LimbFriction;

    fn scenario(preset: Preset, gains: GainSet) -> crate::scenario::Scenario {
        paper_scenario(
            ControllerKind::BpNetwork,
            HybridMode::WrenchConsistent,
            preset,
            gains,
            Params::paper(),
            1,
        )
        .unwrap()
    }

    fn file_with_friction() -> ParamsFile {
        let mut f = ParamsFile::of(Params::paper());
        f.friction = [LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 0.0,
        }; 4];
        f
    }

    /// No options: the scenario's own configuration, whatever the preset
    /// (paper_scenario already applied the preset's default).
    #[test]
    fn no_options_keep_the_scenario() {
        for preset in [Preset::Ideal, Preset::Realistic] {
            for gains in [GainSet::Default, GainSet::Paper] {
                let s = scenario(preset, gains);
                let c = configure_controller(
                    s.controller,
                    preset,
                    gains,
                    &ControllerOptions::default(),
                )
                .unwrap();
                assert_eq!(c, s.controller, "{preset:?} {gains:?}");
            }
        }
        let realistic = scenario(Preset::Realistic, GainSet::Default).controller;
        assert_eq!(
            compensations_in(&realistic),
            Compensations {
                friction: false,
                ..Compensations::ALL
            },
            "no params file, no friction table"
        );
    }

    /// A params file with friction switches the friction feed-forward on
    /// (realistic default), with its table; `compensate`, `drive` and the
    /// observer bandwidth land where they say.
    #[test]
    fn options_land_in_the_configuration() {
        let file = file_with_friction();
        let s = scenario(Preset::Realistic, GainSet::Default);
        let drive = DriveModel {
            time_constant: 3e-3,
            delay: 2,
        };
        let c = configure_controller(
            s.controller,
            Preset::Realistic,
            GainSet::Default,
            &ControllerOptions {
                params: Some(&file),
                observer_bandwidth: Some(90.0),
                drive: Some(drive),
                ..ControllerOptions::default()
            },
        )
        .unwrap();
        assert_eq!(compensations_in(&c), Compensations::ALL);
        assert_eq!(c.friction.unwrap().limbs, file.friction);
        assert_eq!(c.observer.unwrap().bandwidth, 90.0);
        assert_eq!(c.drive, drive);
        let only = Compensations::parse("friction,delay").unwrap();
        let c = configure_controller(
            s.controller,
            Preset::Realistic,
            GainSet::Default,
            &ControllerOptions {
                params: Some(&file),
                compensate: Some(only),
                ..ControllerOptions::default()
            },
        )
        .unwrap();
        assert_eq!(compensations_in(&c), only);
        assert_eq!(c.drive, Preset::Realistic.drive_model());
        // The bandwidth is the gain design's: the same as with_bandwidth.
        let c = configure_controller(
            s.controller,
            Preset::Realistic,
            GainSet::Default,
            &ControllerOptions {
                bandwidth: Some(50.0),
                ..ControllerOptions::default()
            },
        )
        .unwrap();
        assert_eq!(
            c.position,
            s.controller.with_bandwidth(50.0).unwrap().position
        );
        assert_ne!(c.position, s.controller.position);
    }

    #[test]
    fn the_paper_gains_refuse_design_and_compensation_options() {
        let s = scenario(Preset::Realistic, GainSet::Paper);
        let with = |options: ControllerOptions<'_>| {
            configure_controller(s.controller, Preset::Realistic, GainSet::Paper, &options)
        };
        assert_eq!(
            with(ControllerOptions {
                bandwidth: Some(50.0),
                ..ControllerOptions::default()
            }),
            Err(SetupError::BandwidthWithPaperGains)
        );
        assert_eq!(
            with(ControllerOptions {
                compensate: Some(Compensations::ALL),
                ..ControllerOptions::default()
            }),
            Err(SetupError::CompensateWithPaperGains)
        );
        let none = with(ControllerOptions {
            compensate: Some(Compensations::NONE),
            ..ControllerOptions::default()
        });
        assert_eq!(none, Ok(s.controller));
        let bad = scenario(Preset::Ideal, GainSet::Default);
        assert!(matches!(
            configure_controller(
                bad.controller,
                Preset::Ideal,
                GainSet::Default,
                &ControllerOptions {
                    bandwidth: Some(-1.0),
                    ..ControllerOptions::default()
                }
            ),
            Err(SetupError::Bandwidth(-1.0, _))
        ));
    }

    /// At 200 Hz the default design drops to ω T_s = 0.2 (40 rad/s for the
    /// BP networks; the joint PID's 30 rad/s stays), unless a bandwidth is
    /// given; at 1 kHz nothing changes.
    #[test]
    fn slow_sampling_lowers_the_default_bandwidth() {
        for (kind, nominal) in [
            (
                ControllerKind::BpNetwork,
                pm_core::control::gains::DEFAULT_BANDWIDTH,
            ),
            (
                ControllerKind::Pid,
                pm_core::control::gains::JOINT_BANDWIDTH,
            ),
        ] {
            let mut s = paper_scenario(
                kind,
                HybridMode::WrenchConsistent,
                Preset::Ideal,
                GainSet::Default,
                Params::paper(),
                1,
            )
            .unwrap();
            let at = |c: HybridConfig, options: &ControllerOptions<'_>| {
                configure_controller(c, Preset::Ideal, GainSet::Default, options).unwrap()
            };
            let none = ControllerOptions::default();
            assert_eq!(at(s.controller, &none), s.controller);
            s.controller.sample_time = 5e-3;
            let slow = at(s.controller, &none);
            let want = s.controller.with_bandwidth(nominal.min(40.0)).unwrap();
            assert_eq!(slow.position, want.position, "{kind:?}");
            let chosen = ControllerOptions {
                bandwidth: Some(60.0),
                ..ControllerOptions::default()
            };
            assert_eq!(
                at(s.controller, &chosen).position,
                s.controller.with_bandwidth(60.0).unwrap().position
            );
        }
    }

    #[test]
    fn plant_friction_scales_and_bad_factors_are_refused() {
        let mut plant = scenario(Preset::Realistic, GainSet::Default).plant;
        scale_plant_friction(&mut plant, 1.5).unwrap();
        assert_eq!(
            (plant.friction.viscous, plant.friction.coulomb),
            (60.0, 22.5)
        );
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let before = plant.friction;
            assert!(matches!(
                scale_plant_friction(&mut plant, bad),
                Err(SetupError::FrictionScale(_))
            ));
            assert_eq!(plant.friction, before);
        }
    }
}
