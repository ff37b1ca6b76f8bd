//! A run as an MCAP recording (the [`crate::recording`] schemas) and as CSV
//! figure data.
//!
//! Per sample: `/task`, `/joints` (true lengths and rates against `IK(X_d)`),
//! `/forces` (commanded `Γ`, desired `τ_d`, and as "measured" the forces
//! transmitted to limbs 1–3 with limb 4's load-cell reading), `/controller`
//! (the BP-network gains, the compensations' terms), `/tf` (the platform
//! pose) and `/tcp` (the tool tip of the scenario's tool against the
//! reference's); every [`SCENE_PERIOD_NS`](crate::recording::SCENE_PERIOD_NS)
//! of simulation time (every 20th sample at 1 kHz), `/scene` (the plant's
//! mechanism at the true pose, [`SceneUpdate::mechanism`]); for a
//! machine-tool test, `/contour`
//! ([`RunRecorder::record_contour`]); at the end a
//! `metrics` metadata record holding the metrics JSON.
//!
//! Messages carry the sample's time `t` on the reference's clock, negative
//! during a lead-in ([`crate::lead_in`]); MCAP log times are nanoseconds
//! since the first sample recorded or `t = 0`, whichever is earlier, so
//! that they never go below zero (a run without lead-in: `t` in ns).

use crate::metrics::{ContourPoint, Metrics};
use crate::recording::{
    ContourSample, ControllerSample, EstimatesSample, FileSummary, ForceSample, FrameTransform,
    JointSample, PathSample, Recorder, RecorderOptions, RecordingError, SceneUpdate, TaskSample,
    TcpSample, Time, Topic,
};
use crate::scenario::{Sample, Scenario};
use pm_core::Params;
use pm_core::pose::pose;
use pm_core::tool::Tool;
use std::io::Write;
use std::path::Path;

/// Streams samples into an MCAP file as a run produces them.
pub struct RunRecorder {
    recorder: Recorder,
    controller: String,
    mode: String,
    tool: Tool,
    /// The plant's geometry, drawn in `/scene` (the true pose's).
    params: Params,
    error: Option<RecordingError>,
    /// The log times' origin (s on the samples' clock; module docs), set
    /// by the first record.
    origin: Option<f64>,
}

impl RunRecorder {
    /// Creates the file at `path` for `scenario`.
    ///
    /// # Errors
    /// [`RecordingError`] if the file cannot be created.
    pub fn create(path: impl AsRef<Path>, scenario: &Scenario) -> Result<Self, RecordingError> {
        Self::create_with_options(path, scenario, &RecorderOptions::default())
    }

    /// Creates the file at `path` for `scenario` with the recorder's
    /// `options` (e.g. [`Encoding::Protobuf`](crate::recording::Encoding)).
    ///
    /// # Errors
    /// [`RecordingError`] if the file cannot be created.
    pub fn create_with_options(
        path: impl AsRef<Path>,
        scenario: &Scenario,
        options: &RecorderOptions,
    ) -> Result<Self, RecordingError> {
        Ok(Self {
            recorder: Recorder::create_with_options(path, options)?,
            controller: scenario.labels.controller.into(),
            mode: scenario.labels.mode.into(),
            tool: scenario.tool,
            params: scenario.plant.params,
            error: None,
            origin: None,
        })
    }

    /// Records one sample. The first write error is kept and returned by
    /// [`Self::finish`]; later samples are then skipped.
    pub fn record(&mut self, s: &Sample) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.write(s) {
            self.error = Some(e);
        }
    }

    /// The MCAP log time of a record at `t` (s; module docs).
    fn log_time(&mut self, t: f64) -> u64 {
        let origin = *self.origin.get_or_insert(t.min(0.0));
        Time::since(t, origin).as_nanos()
    }

    fn write(&mut self, s: &Sample) -> Result<(), RecordingError> {
        let ns = self.log_time(s.t);
        let r = &mut self.recorder;
        r.write(
            ns,
            &TaskSample::new(s.t, &s.task, &s.reference.position, &s.task_rate),
        )?;
        r.write(
            ns,
            &JointSample::new(s.t, &s.lengths, &s.lengths_d, &s.rates),
        )?;
        let mut measured = s.transmitted;
        measured[3] = s.measured_force;
        r.write(
            ns,
            &ForceSample::new(s.t, &s.command, &s.desired_forces, &measured),
        )?;
        r.write(
            ns,
            &ControllerSample::new(
                s.t,
                &self.controller,
                &self.mode,
                "running".into(),
                Some(&s.status.network_gains),
            )
            .with_compensation(Some(&s.status)),
        )?;
        if let Some(theta) = &s.status.estimates {
            r.write(ns, &EstimatesSample::new(s.t, theta))?;
        }
        if let Ok(p) = pose(&s.task) {
            r.write(
                ns,
                &FrameTransform::platform_in_base(Time::from_nanos(ns), &p),
            )?;
        }
        r.write(
            ns,
            &TcpSample::new(s.t, &self.tool, &s.task, &s.reference.position),
        )?;
        if r.is_due(Topic::Scene, ns)
            && let Ok(scene) =
                SceneUpdate::mechanism(Time::from_nanos(ns), &self.params, &self.tool, &s.task)
        {
            r.write(ns, &scene)?;
        }
        Ok(())
    }

    /// Records a machine-tool test's contour point on `/contour` (errors as
    /// [`Self::record`]).
    pub fn record_contour(&mut self, p: &ContourPoint) {
        if self.error.is_some() {
            return;
        }
        let ns = self.log_time(p.t);
        if let Err(e) = self.recorder.write(ns, &ContourSample::from(p)) {
            self.error = Some(e);
        }
    }

    /// Records a CAM program's run point on `/path` (errors as
    /// [`Self::record`]).
    pub fn record_path(&mut self, p: &crate::path::run::PathPoint) {
        if self.error.is_some() {
            return;
        }
        let ns = self.log_time(p.t);
        if let Err(e) = self.recorder.write(ns, &PathSample::from(p)) {
            self.error = Some(e);
        }
    }

    /// Writes the metrics as a `metrics` metadata record and finishes the file.
    ///
    /// # Errors
    /// The first recording error of the run, or of finishing.
    pub fn finish(mut self, metrics: &Metrics) -> Result<FileSummary, RecordingError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let json = serde_json::to_string(metrics).unwrap_or_default();
        self.recorder.write_metadata("metrics", [("json", json)])?;
        self.recorder.finish()
    }
}

/// The data of the paper's Figs 6–17 for one run as CSV: time, joint
/// errors (Figs 6–9), force errors `Γ − τ_d` of limbs 1–3 (Figs 10–12),
/// desired lengths (Fig 13) and forces (Fig 14), and actual against desired
/// z, α, β (Figs 15–17).
///
/// # Errors
/// I/O errors of `out`.
pub fn write_figure_csv(out: &mut impl Write, samples: &[Sample]) -> std::io::Result<()> {
    writeln!(
        out,
        "t,e1,e2,e3,e4,force_err1,force_err2,force_err3,d1_d,d2_d,d3_d,d4_d,tau1_d,tau2_d,tau3_d,tau4_d,z,z_d,alpha,alpha_d,beta,beta_d"
    )?;
    for s in samples {
        let e = s.lengths_d - s.lengths;
        let fe = s.command - s.desired_forces;
        let (x, xd) = (s.task, s.reference.position);
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t,
            e[0],
            e[1],
            e[2],
            e[3],
            fe[0],
            fe[1],
            fe[2],
            s.lengths_d[0],
            s.lengths_d[1],
            s.lengths_d[2],
            s.lengths_d[3],
            s.desired_forces[0],
            s.desired_forces[1],
            s.desired_forces[2],
            s.desired_forces[3],
            x[0],
            xd[0],
            x[1],
            xd[1],
            x[2],
            xd[2]
        )?;
    }
    Ok(())
}
