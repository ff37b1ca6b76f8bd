//! # pm-sim: the simulator of the 2RPU-2SPR mechanism
//!
//! The simulated counterpart of the machine that pm-core controls (issue 5):
//! numerical integration of the plant, and recording of a run for Foxglove
//! and for the daemon's live recordings, which share its schemas.
//!
//! * [`integrators`]: explicit Runge–Kutta methods over a small
//!   [`integrators::System`] trait — fixed-step Bogacki–Shampine 3(2) (the
//!   paper's ode3 at 1 ms), RK4, Dormand–Prince 5 and the adaptive
//!   Dormand–Prince 5(4) pair with error control, on fixed-size `nalgebra`
//!   vectors, allocation-free.
//! * [`plant`]: the exact model driven through lagged, friction-loaded
//!   drives, with seeded sensors and an optional cutting load.
//! * [`scenario`]: the paper's 5 s run (eq 43–45) on the `ideal` or
//!   `realistic` preset, either controller and hybrid mode; [`metrics`]: its
//!   figures of merit, the tool tip's among them; [`lead_in`]: the
//!   jerk-limited entry from rest into a reference that moves at 0 (eq 44
//!   does); [`setup`]: the
//!   `pm-sim paper` options (params file, bandwidths, compensations, plant
//!   friction) that every front end shares.
//! * [`machine_test`]: the machine-tool tests of SPEC §7 (the head's circle
//!   and cone) as scenarios, with their contour error.
//! * [`optimal`]: the force distribution as a QP and the force capability
//!   as an LP, with clarabel.
//! * [`sweep`]: sweeps and Monte Carlo over the scenario (grid axes,
//!   seeded draws), in parallel on rayon into a resumable CSV.
//! * [`calibration`]: kinematic calibration of the joint geometry from
//!   lengths and external poses (weighted LM, identifiability); [`pose_set`]:
//!   its measurement sets (CSV, MCAP).
//! * [`recording`]: the recorded message types and their JSON Schemas (one
//!   definition each), an MCAP [`recording::Recorder`] and a reader
//!   ([`recording::Recording`]).
//!
//! Units are SI (m, rad, N, s) and frames those of the project's SPEC; times
//! in recordings are seconds since the start of a run (`t`) or nanoseconds
//! (MCAP log times).
#![deny(missing_docs)]

pub mod accuracy;
pub mod calibration;
pub mod console;
pub mod coverage;
pub mod excitation;
pub mod identification;
pub mod integrators;
pub mod lead_in;
pub mod machine_test;
pub mod metrics;
pub mod optimal;
pub mod params_file;
pub mod path;
pub mod plant;
pub mod pose_set;
pub mod record;
pub mod recording;
pub mod scenario;
pub mod setup;
pub mod sweep;
