//! The tunable parameters of a running [`super::hybrid::HybridController`]
//! ([`Tuning`]), checked by the controller's own validation and applied
//! bumplessly between two samples ([`super::hybrid::HybridController::retune`]).
//!
//! ## Groups and bumpless transfer
//! | group | applies to | bumpless by |
//! |---|---|---|
//! | [`TuningGroup::ForceLaw`] `K_v`, `K_i` | both laws | the force law's integral ([`super::force::ForceLaw::retune`]) |
//! | [`TuningGroup::PidGains`] | [`super::hybrid::PositionLaw::JointPid`] | the PID's integral ([`super::pid::Pid::retune`]) |
//! | [`TuningGroup::BpNetwork`] η, amplification | [`super::hybrid::PositionLaw::BpNetwork`] | the incremental form ([`super::bp_network::BpPid::retune`]) |
//! | [`TuningGroup::Distribution`] | both | limb 4: the force law's integral absorbs the change of `τ_d4`; limbs 1–3 follow from `u_p` and `u_f` in `WrenchConsistent` mode. In `PaperSelection` mode limbs 1–3 take `τ_d` directly and **step** |
//! | [`TuningGroup::ForceLimit`] | both | nothing to absorb: a command inside the new limit is unchanged; one outside is clamped to it (a step, by intent) |
//! | [`TuningGroup::Friction`] the friction feed-forward (on, off, values) | both | nothing: the switching cycle's command is the old one's, from the next on the feed-forward is the new one (a step of the change of `f̂_fr`, by intent: at most the change of `F_c + c_v abs(ḋ_d) + f_0` per limb, a few newtons for a re-identified table; the feedback takes up the rest) |
//!
//! A group that does not fit the running position law (PID gains for a
//! BP-network controller, say) is refused ([`RetuneCause::NotApplicable`]).
//! Exact transfer also needs the force law's `K_i' > 0` and its absorbed
//! integral inside `integral_limit` (see [`super::force::ForceLaw::retune`]).

use super::ControlError;
use super::bp_network::Amplification;
use super::friction::FrictionCompensation;
use super::hybrid::DesiredForces;
use super::pid::PidGains;
use crate::{JointVector, Real};
use core::fmt;

/// A change of some of a running controller's parameters; `None` keeps a
/// group as it is.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tuning {
    /// Force law `(K_v, K_i)` of limb 4.
    pub force_law: Option<(Real, Real)>,
    /// Joint PID gains of limbs 1–3.
    pub pid_gains: Option<PidGains<3>>,
    /// BP-network learning rate η and amplification per coordinate.
    pub network: Option<(Real, [Amplification; 3])>,
    /// The desired-force distribution.
    pub desired_forces: Option<DesiredForces>,
    /// Command saturation per limb (N, > 0).
    pub force_limit: Option<JointVector>,
    /// The friction feed-forward: `Some(None)` switches it off,
    /// `Some(Some(f))` on with `f`.
    pub friction: Option<Option<FrictionCompensation>>,
}

/// A group of [`Tuning`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TuningGroup {
    /// [`Tuning::force_law`].
    ForceLaw,
    /// [`Tuning::pid_gains`].
    PidGains,
    /// [`Tuning::network`].
    BpNetwork,
    /// [`Tuning::desired_forces`].
    Distribution,
    /// [`Tuning::force_limit`].
    ForceLimit,
    /// [`Tuning::friction`].
    Friction,
}

/// Why a group was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RetuneCause {
    /// The group does not fit the running position law.
    NotApplicable,
    /// A value out of its range (the controller's own validation).
    Invalid(ControlError),
}

/// A refused [`Tuning`]: nothing of it was applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetuneError {
    /// The first group refused.
    pub group: TuningGroup,
    /// Why.
    pub cause: RetuneCause,
}

impl fmt::Display for RetuneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.cause {
            RetuneCause::NotApplicable => {
                write!(
                    f,
                    "{:?} does not apply to the running controller",
                    self.group
                )
            }
            RetuneCause::Invalid(e) => write!(f, "{:?}: {e}", self.group),
        }
    }
}

impl core::error::Error for RetuneError {}

#[cfg(test)]
mod tests {
    use super::super::bp_network::{BpPid, BpPidConfig};
    use super::super::force::{ForceLaw, ForceLawConfig};
    use super::super::hybrid::{HybridConfig, HybridController, Measurement};
    use super::super::pid::{Pid, PidConfig};
    use super::*;
    use crate::inverse_kinematics::inverse_kinematics;
    use crate::trajectory::paper_trajectory;
    use crate::{Params, TaskVector};
    use nalgebra::Vector3;

    const K: usize = 300;
    const N: usize = 600;
    const TS: Real = 1e-3;

    /// A varying error signal per channel.
    fn signal(k: usize, c: usize) -> Real {
        let t = k as Real * TS;
        1e-3 * (3.0 * t + c as Real).sin() + 2e-4 * (17.0 * t).cos()
    }

    /// Three PIDs fed the same errors: A retuned between samples K − 1 and
    /// K, B never, C with the new gains from the start. The new gains on
    /// A's absorbed state reproduce sample K − 1's output, so from K on A's
    /// output differs from C's by the constant B(K − 1) − C(K − 1): the new
    /// gains act, on the absorbed integral.
    #[test]
    fn pid_retune_is_bumpless_then_follows_the_new_gains() {
        let old = PidGains::uniform(1100.0, 20.0, 20.0);
        let mut new = PidGains::uniform(1500.0, 60.0, 8.0);
        new.kp[2] = 900.0;
        let (mut a, mut b) = (
            Pid::<3>::new(PidConfig::new(old)).unwrap(),
            Pid::<3>::new(PidConfig::new(old)).unwrap(),
        );
        let mut c = Pid::<3>::new(PidConfig::new(new)).unwrap();
        let zero = Vector3::zeros();
        let mut offset = None;
        for k in 0..N {
            let r = Vector3::from_fn(|i, _| signal(k, i));
            if k == K {
                a.retune(new).unwrap();
            }
            let (ua, ub, uc) = (
                a.step(&r, &zero, TS).unwrap().output,
                b.step(&r, &zero, TS).unwrap().output,
                c.step(&r, &zero, TS).unwrap().output,
            );
            if k < K {
                assert_eq!(ua, ub);
            }
            if k == K - 1 {
                offset = Some(ub - uc);
            }
            if k >= K {
                let d = ua - uc - offset.unwrap();
                assert!(d.amax() < 1e-9, "sample {k}: {d}");
            }
        }
        // The new gains changed the output (the test can fail).
        let r = Vector3::from_fn(|i, _| signal(N, i));
        let (ua, ub) = (
            a.step(&r, &zero, TS).unwrap(),
            b.step(&r, &zero, TS).unwrap(),
        );
        assert!((ua.output - ub.output).amax() > 1e-3);
        assert!(a.retune(PidGains::uniform(-1.0, 0.0, 0.0)).is_err());
    }

    /// As for the PID, the force law: from K on a constant offset to a law
    /// that always had the new gains, the offset of sample K − 1.
    #[test]
    fn force_law_retune_is_bumpless_then_follows_the_new_gains() {
        let config = ForceLawConfig::default();
        let (mut a, mut b) = (
            ForceLaw::new(config).unwrap(),
            ForceLaw::new(config).unwrap(),
        );
        let new = ForceLawConfig {
            kv: 0.2,
            ki: 80.0,
            ..config
        };
        let mut c = ForceLaw::new(new).unwrap();
        let mut offset = 0.0;
        for k in 0..N {
            let desired = 40.0 + 1e3 * signal(k, 0);
            let measured = 40.0 + 1e3 * signal(k, 1);
            if k == K {
                a.retune(new.kv, new.ki, 0.0).unwrap();
            }
            let ua = a.step(desired, measured, TS).unwrap().output;
            let ub = b.step(desired, measured, TS).unwrap().output;
            let uc = c.step(desired, measured, TS).unwrap().output;
            if k == K - 1 {
                offset = ub - uc;
            }
            if k >= K {
                assert!((ua - uc - offset).abs() < 1e-9, "sample {k}");
            }
        }
        assert!(a.retune(f64::NAN, 1.0, 0.0).is_err());
    }

    /// The BP-network PID with frozen weights (η = 0, so the gains depend
    /// only on the inputs): after a new amplification at K, A's increments
    /// are those of a network that always had it.
    #[test]
    fn network_retune_is_bumpless_by_construction() {
        let amp = Amplification::PerTerm {
            k_p: 3000.0,
            k_i: 500.0,
            k_d: 80.0,
        };
        let new = Amplification::PerTerm {
            k_p: 4500.0,
            k_i: 100.0,
            k_d: 120.0,
        };
        let mut config = BpPidConfig::new(amp);
        config.learning_rate = 0.0;
        let (mut a, mut b) = (BpPid::new(config).unwrap(), BpPid::new(config).unwrap());
        let mut c = BpPid::new(BpPidConfig {
            amplification: new,
            ..config
        })
        .unwrap();
        let mut offset = 0.0;
        for k in 0..N {
            let r = signal(k, 0);
            if k == K {
                a.retune(0.0, new).unwrap();
            }
            let ua = a.step(r, 0.0, TS).unwrap().output;
            let ub = b.step(r, 0.0, TS).unwrap().output;
            let uc = c.step(r, 0.0, TS).unwrap().output;
            if k < K {
                assert_eq!(ua, ub);
            }
            if k == K - 1 {
                offset = ub - uc;
            }
            // From K the increments are C's: the offset of K − 1 stays.
            if k >= K {
                assert!((ua - uc - offset).abs() < 1e-9, "sample {k}");
            }
        }
        assert!(a.retune(-1.0, new).is_err());
    }

    fn measurement(params: &Params, k: usize) -> Measurement {
        let t = k as Real * TS;
        let x = paper_trajectory(t).position + TaskVector::new(signal(k, 0), signal(k, 1), 0.0);
        let lengths = inverse_kinematics(params, &x).unwrap().lengths;
        let next = paper_trajectory(t + TS).position
            + TaskVector::new(signal(k + 1, 0), signal(k + 1, 1), 0.0);
        let rates = (inverse_kinematics(params, &next).unwrap().lengths - lengths) / TS;
        Measurement {
            lengths,
            rates,
            force: 40.0 + 1e3 * signal(k, 2),
            vision: None,
        }
    }

    /// The whole controller, both laws: retuned before sample K, its
    /// command at K equals that of an untouched twin (an independent
    /// controller fed the same samples) to 1e-9 N, and differs after.
    #[test]
    fn controller_retune_is_bumpless_at_the_switch() {
        let params = Params::paper();
        let pid_tuning = Tuning {
            force_law: Some((0.3, 80.0)),
            pid_gains: Some(PidGains::uniform(1500.0, 40.0, 30.0)),
            desired_forces: Some(DesiredForces::Bounded(crate::distribution::ForceBounds {
                min: JointVector::repeat(-1500.0),
                max: JointVector::repeat(1500.0),
            })),
            force_limit: Some(JointVector::repeat(1800.0)),
            ..Tuning::default()
        };
        let amp = |k: Real| Amplification::PerTerm {
            k_p: k,
            k_i: k / 10.0,
            k_d: k / 50.0,
        };
        let network_tuning = Tuning {
            force_law: Some((0.3, 80.0)),
            network: Some((0.005, [amp(4000.0), amp(300.0), amp(300.0)])),
            ..Tuning::default()
        };
        for (config, tuning) in [
            (HybridConfig::conventional(params).unwrap(), pid_tuning),
            (HybridConfig::proposed(params).unwrap(), network_tuning),
        ] {
            let mut a = HybridController::new(config).unwrap();
            let mut b = HybridController::new(config).unwrap();
            let mut after = 0.0_f64;
            for k in 0..N {
                let m = measurement(&params, k);
                let r = paper_trajectory(k as Real * TS);
                if k == K {
                    a.retune(&tuning).unwrap();
                    // Pending until the step: the next step's configuration
                    // is the new one, the one in effect still the old.
                    assert_eq!(a.config(), b.config());
                    assert_ne!(a.next_config(), b.config());
                }
                let (ga, gb) = (a.step(&m, &r).unwrap(), b.step(&m, &r).unwrap());
                if k <= K {
                    let d = (ga.forces - gb.forces).amax();
                    assert!(d < 1e-9, "sample {k}: {}", ga.forces - gb.forces);
                } else {
                    after = after.max((ga.forces - gb.forces).amax());
                }
            }
            assert!(after > 1e-3, "the new parameters act: {after}");
            assert_eq!(a.next_config(), a.config());
            assert_ne!(a.config(), b.config());
        }
    }

    #[test]
    fn groups_that_do_not_fit_or_are_invalid_are_refused_whole() {
        let params = Params::paper();
        let mut network = HybridController::new(HybridConfig::proposed(params).unwrap()).unwrap();
        let before = network.clone();
        let e = network
            .retune(&Tuning {
                force_law: Some((0.3, 80.0)),
                pid_gains: Some(PidGains::uniform(1.0, 1.0, 1.0)),
                ..Tuning::default()
            })
            .unwrap_err();
        assert_eq!(e.group, TuningGroup::PidGains);
        assert_eq!(e.cause, RetuneCause::NotApplicable);
        assert_eq!(network, before, "nothing applied");
        let e = network
            .retune(&Tuning {
                force_law: Some((0.3, -1.0)),
                ..Tuning::default()
            })
            .unwrap_err();
        assert_eq!(e.group, TuningGroup::ForceLaw);
        let e = network
            .retune(&Tuning {
                force_limit: Some(JointVector::new(1.0, 1.0, 0.0, 1.0)),
                ..Tuning::default()
            })
            .unwrap_err();
        assert_eq!(e.group, TuningGroup::ForceLimit);
        let e = network
            .retune(&Tuning {
                desired_forces: Some(DesiredForces::Bounded(crate::distribution::ForceBounds {
                    min: JointVector::repeat(10.0),
                    max: JointVector::repeat(-10.0),
                })),
                ..Tuning::default()
            })
            .unwrap_err();
        assert_eq!(e.group, TuningGroup::Distribution);
        let mut pid = HybridController::new(HybridConfig::conventional(params).unwrap()).unwrap();
        let e = pid
            .retune(&Tuning {
                network: Some((0.01, [Amplification::Single(1.0); 3])),
                ..Tuning::default()
            })
            .unwrap_err();
        assert_eq!(e.group, TuningGroup::BpNetwork);
    }
}
