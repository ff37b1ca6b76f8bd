//! Tool paths from CAM (issue 35): the readers' refusals with their exact
//! messages, the head/axes split against pm-core's tool tip, the smoothing
//! against finite differences and its tolerance, stage (a) against closed
//! forms and against an LP whose variables are the forces (clarabel),
//! stage (b) sampled at 1 kHz against the limits, and the CLI.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
use pm_core::distribution::{ForceBounds, bounded};
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::pose::pose;
use pm_core::tool::{Tool, tool_tip};
use pm_core::{Params, Real, TaskVector, Vec3};
use pm_sim::path::geometry::GeometrySettings;
use pm_sim::path::motion::JerkSettings;
use pm_sim::path::topp::{Limits, Problem, Workspace, plan};
use pm_sim::path::{Format, PlanSettings, SmoothPath, parse_program, plan_program};

fn csv(text: &str) -> Result<pm_sim::path::Program, String> {
    parse_program("prog.csv", text, Format::Csv).map_err(|e| e.to_string())
}

fn cl(text: &str) -> Result<pm_sim::path::Program, String> {
    parse_program("prog.cl", text, Format::Cldata).map_err(|e| e.to_string())
}

/// Each `(text, format, message)`: the program `text` is refused with
/// exactly `message`.
fn assert_refusals(cases: &[(&str, Format, &str)]) {
    for &(text, format, message) in cases {
        let got = match format {
            Format::Csv => csv(text),
            Format::Cldata => cl(text),
        };
        assert_eq!(got.err().as_deref(), Some(message), "{text:?}");
    }
}

#[test]
fn csv_points_are_read_in_si_units_and_a_blank_feed_keeps_the_last() {
    let p = csv("x,y,z,i,j,k,feed\n1,2,3,0,0,2,600\n\n# a comment\n4,5,6,0,3,4,\n7,8,9,1,0,0\n")
        .expect("reads");
    assert_eq!(p.points.len(), 3);
    assert_eq!(p.points[0].line, 2);
    assert_eq!(p.points[1].line, 5);
    assert!((p.points[0].tip - Vec3::new(1e-3, 2e-3, 3e-3)).amax() < 1e-18);
    assert_eq!(p.points[0].axis, Vec3::new(0.0, 0.0, 1.0));
    assert!((p.points[1].axis - Vec3::new(0.0, 0.6, 0.8)).amax() < 1e-15);
    for q in &p.points {
        assert_eq!(q.feed, Some(0.6 / 60.0));
    }
}

#[test]
fn cldata_reads_units_feeds_rapids_comments_and_continuations() {
    let text = "PARTNO/TEST $$ a part\nUNITS/INCHES\nMULTAX/ON\nCUTTER/0.5\n\
                FEDRAT/10.0,IPM\nGOTO/1,0,0,$\n0,0,1\nRAPID\nGOTO/2,0,0,0,0,1\n\
                FEDRAT/MMPM,300\nGOTO/3,0,0,0,1,1\nFINI\n";
    let p = cl(text).expect("reads");
    assert_eq!(p.points.len(), 3);
    assert_eq!(p.points[0].line, 6);
    assert!((p.points[0].tip.x - 0.0254).abs() < 1e-15);
    assert!((p.points[0].feed.expect("feed") - 0.254 / 60.0).abs() < 1e-15);
    assert_eq!(p.points[1].feed, None);
    assert!((p.points[2].feed.expect("feed") - 0.3 / 60.0).abs() < 1e-15);
    assert!((p.cutter_diameter.expect("cutter") - 0.0127).abs() < 1e-15);
    // MULTAX/OFF: three values, the vertical tool.
    let p = cl("FEDRAT/100\nGOTO/1,2,3\n").expect("reads");
    assert_eq!(p.points[0].axis, Vec3::new(0.0, 0.0, 1.0));
}

#[test]
fn every_refusal_names_the_file_the_line_and_the_reason() {
    let cases: [(&str, Format, &str); 19] = [
        (
            "1,2,3,0,0,1,100\n1,2,3,4\n",
            Format::Csv,
            "prog.csv:2: malformed: 4 fields, expected x,y,z,i,j,k[,feed]",
        ),
        (
            "1,2,3,0,0,1,100\n1,abc,3,0,0,1\n",
            Format::Csv,
            "prog.csv:2: malformed: y `abc` is not a number",
        ),
        (
            "1,2,3,0,0,1,100\n1,2,3,0,0,0\n",
            Format::Csv,
            "prog.csv:2: zero tool vector",
        ),
        (
            "1,NaN,3,0,0,1,100\n",
            Format::Csv,
            "prog.csv:1: y is not finite",
        ),
        (
            "1,2,3,0,0,1,inf\n",
            Format::Csv,
            "prog.csv:1: feed is not finite",
        ),
        (
            "1,2,3,0,0,1,0\n",
            Format::Csv,
            "prog.csv:1: feed 0 is not positive",
        ),
        (
            "1,2,3,0,0,1,-50\n",
            Format::Csv,
            "prog.csv:1: feed -50 is not positive",
        ),
        (
            "1,2,3,0,0,1\n",
            Format::Csv,
            "prog.csv:1: no feed programmed before this move",
        ),
        (
            "x,y,z,i,j,k,feed\n",
            Format::Csv,
            "prog.csv:0: no cutter-location point",
        ),
        (
            "FEDRAT/100\nGOTO/1,2,3,0,0,1\n",
            Format::Cldata,
            "prog.cl:2: GOTO with a tool vector needs MULTAX/ON",
        ),
        (
            "MULTAX/ON\nFEDRAT/100\nGOTO/1,2\n",
            Format::Cldata,
            "prog.cl:3: malformed: GOTO with 2 values, expected 3 or 6",
        ),
        (
            "MULTAX/ON\nFEDRAT/100\n$$ comment\nGOTO/1,2,3,$\n0,0,0\n",
            Format::Cldata,
            "prog.cl:4: zero tool vector",
        ),
        (
            "MULTAX/ON\nFEDRAT/100\nGOTO/1,2,NAN,0,0,1\n",
            Format::Cldata,
            "prog.cl:3: z is not finite",
        ),
        (
            "FEDRAT/-5,MMPM\n",
            Format::Cldata,
            "prog.cl:1: feed -5 is not positive",
        ),
        (
            "FEDRAT/MMPM\n",
            Format::Cldata,
            "prog.cl:1: malformed: FEDRAT without a feed",
        ),
        (
            "GOTO/1,2,3\n",
            Format::Cldata,
            "prog.cl:1: no feed programmed before this move",
        ),
        (
            "UNITS/FEET\n",
            Format::Cldata,
            "prog.cl:1: unknown units `FEET`",
        ),
        (
            "CIRCLE/0,0,0,5\n",
            Format::Cldata,
            "prog.cl:1: unsupported statement `CIRCLE`",
        ),
        (
            "FEDRAT/100\nGOTO/1,2,3\nUNITS/MM\n",
            Format::Cldata,
            "prog.cl:3: UNITS after the first move",
        ),
    ];
    assert_refusals(&cases);
    assert_eq!(
        cl("FEDRAT/100\nGOTO/1,2,$\n").err().as_deref(),
        Some("prog.cl:2: continuation at the end of the file")
    );
    assert_eq!(
        cl("FEDRAT/100\n").err().as_deref(),
        Some("prog.cl:0: no cutter-location point")
    );
    assert_eq!(
        cl("FEDRAT/100\nGOTO/1,2,3\nGOTO/1,2,3\n").map(|p| {
            SmoothPath::new(&p, &GeometrySettings::default(), 10)
                .err()
                .map(|e| e.to_string())
        }),
        Ok(Some(
            "prog.cl:2: malformed: the program does not move".into()
        ))
    );
}

#[test]
fn a_path_out_of_the_workspace_is_refused_naming_where_before_any_motion() {
    // 300 mm below the work offset: z = 0.9 − 0.3 − 0.2 = 0.4 m, every limb
    // at the same length, shorter than the stroke less its margin; the
    // first CL point (line 2) is already out.
    let program = cl("FEDRAT/1000\nGOTO/0,0,300\nGOTO/10,0,300\n").expect("reads");
    let params = Params::paper();
    let limbs = inverse_kinematics(&params, &TaskVector::new(0.4, 0.0, 0.0)).expect("ik");
    let expected = format!(
        "prog.cl:2: out of the head's workspace at path length 0.000000 m: limb 1 length {:.6} m outside [0.455, 1.045] m (stroke less 0.005 m)",
        limbs.lengths[0]
    );
    let got = plan_program(&program, &params, &PlanSettings::default()).map(|_| ());
    assert_eq!(got.map_err(|e| e.to_string()), Err(expected));
}

#[test]
fn a_move_that_leaves_the_workspace_part_way_is_refused_where_it_first_does() {
    // A vertical plunge from the home tip 400 mm down: z = 0.7 − s along
    // the move (a straight move is its own smoothing), so on a grid of 401
    // points the first grid point whose limbs (all four equal at α = β = 0)
    // are shorter than 0.455 m is found by the closed form, between the two
    // CL points, not at either.
    let params = Params::paper();
    let k = (0..=400)
        .find(|&k| {
            let z = 0.7 - 0.4 * Real::from(k) / 400.0;
            inverse_kinematics(&params, &TaskVector::new(z, 0.0, 0.0))
                .expect("ik")
                .lengths[0]
                < 0.455
        })
        .expect("leaves");
    let s = 0.4 * Real::from(k) / 400.0;
    assert!(s > 0.2 && s < 0.3, "{s}");
    let length = inverse_kinematics(&params, &TaskVector::new(0.7 - s, 0.0, 0.0))
        .expect("ik")
        .lengths[0];
    let expected = format!(
        "prog.cl:3: out of the head's workspace at path length {s:.6} m: limb 1 length {length:.6} m outside [0.455, 1.045] m (stroke less 0.005 m)"
    );
    let low = cl("FEDRAT/1000\nGOTO/0,0,0\nGOTO/0,0,400\n").expect("reads");
    let settings = PlanSettings {
        grid: Some(401),
        ..PlanSettings::default()
    };
    let got = plan_program(&low, &params, &settings).map(|_| ());
    assert_eq!(got.map_err(|e| e.to_string()), Err(expected));
}

#[test]
fn force_bounds_that_cannot_hold_the_head_at_rest_are_refused() {
    // The platform and limbs weigh ~200 N; four drives of ±10 N cannot
    // hold them at any pose, so the first CL point is refused.
    let program = cl("FEDRAT/1000\nGOTO/0,0,0\nGOTO/10,0,0\n").expect("reads");
    let settings = PlanSettings {
        limits: Limits {
            force: ForceBounds::symmetric(10.0),
            ..Limits::default()
        },
        ..PlanSettings::default()
    };
    let got = plan_program(&program, &Params::paper(), &settings).map(|_| ());
    assert_eq!(
        got.map_err(|e| e.to_string()),
        Err(
            "prog.cl:2: out of the head's workspace at path length 0.000000 m: \
             the force bounds cannot hold the head at rest (limbs 1 and 2)"
                .into()
        )
    );
    // With the SPEC §6 static force (42.855988 N a limb under the
    // minimum-norm distribution at home) as the bound, the same program
    // plans.
    let settings = PlanSettings {
        limits: Limits {
            force: ForceBounds::symmetric(42.86),
            ..Limits::default()
        },
        ..settings
    };
    assert!(plan_program(&program, &Params::paper(), &settings).is_ok());
}

#[test]
fn more_refusals_of_the_readers_with_their_exact_messages() {
    let cases: [(&str, Format, &str); 8] = [
        (
            "MULTAX/YES\n",
            Format::Cldata,
            "prog.cl:1: malformed: MULTAX/YES, expected ON or OFF",
        ),
        (
            "x,y,z,i,j,k,feed\n1,2,3,0,0,1,100\nx,y,z,i,j,k,feed\n",
            Format::Csv,
            "prog.csv:3: malformed: x `x` is not a number",
        ),
        (
            "1,2,3,0,0,1,100\n1,2,3,0,0,1,abc\n",
            Format::Csv,
            "prog.csv:2: malformed: feed `abc` is not a number",
        ),
        (
            "MULTAX/ON\nFEDRAT/100\nGOTO/1,2,3,0,x,1\n",
            Format::Cldata,
            "prog.cl:3: malformed: j `X` is not a number",
        ),
        (
            "CUTTER\n",
            Format::Cldata,
            "prog.cl:1: malformed: CUTTER without a diameter",
        ),
        (
            "FEDRAT/0,IPM\n",
            Format::Cldata,
            "prog.cl:1: feed 0 is not positive",
        ),
        (
            "FEDRAT/inf\n",
            Format::Cldata,
            "prog.cl:1: feed is not finite",
        ),
        (
            "UNITS/MM\nFEDRAT/100\nGOTO/1,2,3\nGOTO/4,5,$\n6 $$ a comment\nLOADTL/3\nSTOP\n",
            Format::Cldata,
            "prog.cl:7: unsupported statement `STOP`",
        ),
    ];
    assert_refusals(&cases);
    // A file that cannot be read names itself, at line 0.
    let missing = std::path::Path::new("/nonexistent/prog.cl");
    assert_eq!(
        pm_sim::path::read_program(missing)
            .err()
            .map(|e| e.to_string()),
        Some("/nonexistent/prog.cl:0: No such file or directory (os error 2)".into())
    );
}

/// A program in the part frame and its points in B by SPEC §8.
const TILTED: &str = "MULTAX/ON\nFEDRAT/600\nGOTO/0,0,0,0,0,1\nGOTO/5,3,-2,0.2,-0.1,0.97\n\
                      GOTO/12,-4,1,-0.15,0.25,0.95\nGOTO/20,0,0,0,0,1\n";

#[test]
fn the_split_puts_the_tip_and_the_axis_back_where_the_program_has_them() {
    let program = cl(TILTED).expect("reads");
    let settings = GeometrySettings::default();
    let path = SmoothPath::new(&program, &settings, 500).expect("path");
    let tool = Tool::default();
    for (k, knot) in path.knots().iter().enumerate() {
        let p = program.points[k];
        // SPEC §8 by hand: t_B = o + diag(1, −1, −1) t_P, n_B = diag(−1, 1, 1) n_P.
        let t_b = Vec3::new(p.tip.x, -p.tip.y, 0.9 - p.tip.z);
        let n_b = Vec3::new(-p.axis.x, p.axis.y, p.axis.z);
        assert!((knot.tip - t_b).amax() < 1e-15);
        assert!((knot.axis - n_b).amax() < 1e-15);
        // The smoothed path passes within the tolerance; its split puts
        // pm-core's tool tip plus the X/Y axes on its tip.
        let sample = path.sample(knot.s);
        let tip = sample.axes + tool_tip(&tool, &pose(&sample.task[0]).expect("pose"));
        assert!(
            (tip - sample.tip[0]).amax() < 1e-13,
            "{tip} {}",
            sample.tip[0]
        );
        assert_eq!(sample.axes.z, 0.0);
        assert!((sample.tip[0] - t_b).norm() <= settings.tolerance);
    }
    // The vertical tool at the part origin is the head at home, axes at zero.
    let first = path.sample(0.0);
    assert!((first.task[0] - TaskVector::new(0.7, 0.0, 0.0)).amax() < 1e-15);
    assert!(first.axes.amax() < 1e-15);
}

#[test]
fn the_smoothing_keeps_its_tolerance_and_its_derivatives_are_exact() {
    let program = cl(TILTED).expect("reads");
    for tolerance in [2e-6, 5e-6, 20e-6, 100e-6] {
        let settings = GeometrySettings {
            tolerance,
            ..GeometrySettings::default()
        };
        let path = SmoothPath::new(&program, &settings, 2000).expect("path");
        let d = path.deviation();
        assert!(d.tip <= tolerance && d.axis * 0.2 <= tolerance, "{d:?}");
        // An independent sampling of the deviation: the programmed path at
        // 20 000 points.
        for k in 0..=20_000 {
            let s = path.length() * Real::from(k) / 20_000.0;
            let (tip, _) = path.programmed(s);
            assert!(
                (path.sample(s).tip[0] - tip).norm() <= tolerance * 1.001,
                "{tolerance} {s}"
            );
        }
        // Derivatives against central differences, across the corners too
        // (at the tighter tolerances the kernel is a few µm wide and the
        // third derivative's rounding, ~1e-16 / w³, hides the difference).
        if tolerance < 20e-6 {
            continue;
        }
        let h = 1e-2 * d.half_width;
        let scan: Vec<_> = (0..=2000)
            .map(|k| path.sample(path.length() * Real::from(k) / 2000.0))
            .collect();
        let tip_scale: [Real; 4] =
            core::array::from_fn(|o| scan.iter().map(|p| p.tip[o].amax()).fold(0.0, Real::max));
        let task_scale: [Real; 3] =
            core::array::from_fn(|o| scan.iter().map(|p| p.task[o].amax()).fold(0.0, Real::max));
        for k in 1..40 {
            let s = path.length() * Real::from(k) / 40.0;
            let (m, p, c) = (path.sample(s - h), path.sample(s + h), path.sample(s));
            for o in 0..3 {
                let fd = (p.tip[o] - m.tip[o]) / (2.0 * h);
                assert!(
                    (fd - c.tip[o + 1]).amax() <= 1e-3 * tip_scale[o + 1],
                    "tip order {o} at {s}: {fd} vs {}",
                    c.tip[o + 1]
                );
            }
            for o in 0..2 {
                let fd = (p.task[o] - m.task[o]) / (2.0 * h);
                assert!(
                    (fd - c.task[o + 1]).amax() <= 1e-3 * task_scale[o + 1],
                    "task order {o} at {s}"
                );
            }
        }
    }
}

fn wide_limits() -> Limits {
    Limits {
        force: ForceBounds::symmetric(1e5),
        joint_speed: 10.0,
        tip_acceleration: Some(1.0),
        friction: None,
        stroke_margin: 0.005,
        feed_scale: 1.0,
    }
}

#[test]
fn a_straight_move_takes_the_closed_form_time() {
    // 100 mm at 6 m/min (0.1 m/s) under 1 m/s²: T = L/F + F/A = 1.1 s.
    let program =
        cl("MULTAX/ON\nFEDRAT/6000\nGOTO/0,0,0,0,0,1\nGOTO/60,0,-80,0,0,1\n").expect("reads");
    let path = SmoothPath::new(&program, &GeometrySettings::default(), 100).expect("path");
    assert!((path.length() - 0.1).abs() < 1e-15);
    let problem = Problem::new(&path, &Params::paper(), &wide_limits(), 2001).expect("problem");
    let profile = plan(&problem, &path, &mut Workspace::default()).expect("plan");
    assert!(
        (profile.duration() - 1.1).abs() < 1e-4,
        "{}",
        profile.duration()
    );
    let top = profile.x.iter().copied().fold(0.0, Real::max).sqrt();
    assert!((top - 0.1).abs() < 1e-9, "{top}");
    let names: Vec<_> = pm_sim::path::limited_stretches(&profile)
        .iter()
        .map(|s| s.0)
        .collect();
    assert_eq!(
        names,
        ["tip_acceleration", "feed", "tip_acceleration", "none"]
    );
}

/// A fast tilting program whose speed the forces limit.
const FAST_TILT: &str = "MULTAX/ON\nFEDRAT/300000\nGOTO/0,0,0,0,0,1\nGOTO/40,0,0,0.3,0,0.95\n\
                         GOTO/80,30,0,0.1,0.35,0.93\nGOTO/100,0,0,0,0,1\n";

/// Max or min of `objective · [u, x]` over the forces as variables (an
/// LP): `J_0ᵀ τ = a u + b x + c`, `min ≤ τ ≤ max`, `0 ≤ x ≤ x_cap`,
/// `|t'| |u| ≤ A`, and `x = x_fixed` if given.
fn force_lp(
    j0: &pm_core::jacobian::InverseJacobian,
    abc: &[TaskVector; 3],
    bounds: &ForceBounds,
    (x_cap, t1, acc): (Real, Real, Real),
    objective: [Real; 2],
    x_fixed: Option<Real>,
) -> Option<[Real; 2]> {
    // Variables [τ1..τ4, u, x].
    let n = 6;
    let mut rows: Vec<Vec<Real>> = Vec::new();
    let mut b = Vec::new();
    for k in 0..3 {
        let mut r: Vec<Real> = (0..4).map(|i| j0[(i, k)]).collect();
        r.push(-abc[0][k]);
        r.push(-abc[1][k]);
        rows.push(r);
        b.push(abc[2][k]);
    }
    let mut zero = 3;
    if let Some(x) = x_fixed {
        let mut r = vec![0.0; n];
        r[5] = 1.0;
        rows.push(r);
        b.push(x);
        zero += 1;
    }
    let mut push = |col: usize, sign: Real, bound: Real| {
        let mut r = vec![0.0; n];
        r[col] = sign;
        rows.push(r);
        b.push(bound);
    };
    for i in 0..4 {
        push(i, 1.0, bounds.max[i]);
        push(i, -1.0, -bounds.min[i]);
    }
    push(5, 1.0, x_cap);
    push(5, -1.0, 0.0);
    push(4, t1, acc);
    push(4, -t1, acc);
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..n {
        for (r, row) in rows.iter().enumerate() {
            if row[c] != 0.0 {
                rowval.push(r);
                nzval.push(row[c]);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows.len(), n, colptr, rowval, nzval);
    let p = CscMatrix::zeros((n, n));
    let q = [0.0, 0.0, 0.0, 0.0, -objective[0], -objective[1]];
    let cones = [
        SupportedConeT::ZeroConeT(zero),
        SupportedConeT::NonnegativeConeT(rows.len() - zero),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        clarabel::solver::SolverStatus::Solved
    )
    .then(|| [solver.solution.x[4], solver.solution.x[5]])
}

#[test]
fn the_zonotope_facets_agree_with_an_lp_whose_variables_are_the_forces() {
    let program = cl(FAST_TILT).expect("reads");
    let geometry = GeometrySettings {
        tolerance: 200e-6,
        ..GeometrySettings::default()
    };
    let path = SmoothPath::new(&program, &geometry, 500).expect("path");
    let params = Params::paper();
    let limits = Limits {
        force: ForceBounds {
            min: pm_core::JointVector::new(-300.0, -250.0, -300.0, 10.0),
            max: pm_core::JointVector::new(300.0, 350.0, 300.0, 320.0),
        },
        joint_speed: 20.0,
        tip_acceleration: Some(50.0),
        ..wide_limits()
    };
    let problem = Problem::new(&path, &params, &limits, 601).expect("problem");
    let mut force_limited = 0;
    for point in &problem.points {
        let limbs = inverse_kinematics(&params, &point.path.task[0]).expect("ik");
        let j0 = body_jacobians(&params, &limbs, Model::Paper).inverse_jacobian;
        let t1 = point.path.tip[1].norm();
        let data = (point.x_cap, t1, 50.0);
        let lp = force_lp(&j0, &point.force, &limits.force, data, [0.0, 1.0], None)
            .expect("the LP is solved");
        let (_, x_max) = point.admissible_x().expect("admissible");
        assert!(
            (lp[1] - x_max).abs() <= 1e-6 * x_max.max(1e-3),
            "x_max {x_max} vs LP {}",
            lp[1]
        );
        if x_max < point.x_cap * (1.0 - 1e-6) {
            force_limited += 1;
        }
        let x = 0.5 * x_max;
        let (lo, hi) = point.u_range(x);
        let up =
            force_lp(&j0, &point.force, &limits.force, data, [1.0, 0.0], Some(x)).expect("max u");
        let down =
            force_lp(&j0, &point.force, &limits.force, data, [-1.0, 0.0], Some(x)).expect("min u");
        assert!(
            (up[0] - hi).abs() <= 1e-6 * hi.abs().max(1.0),
            "{hi} {}",
            up[0]
        );
        assert!(
            (down[0] - lo).abs() <= 1e-6 * lo.abs().max(1.0),
            "{lo} {}",
            down[0]
        );
    }
    assert!(force_limited > 20, "{force_limited} force-limited points");
    // Stage (a)'s profile: every point's forces exist within the bounds
    // (pm-core's closed-form bounded distribution, not the facets).
    let profile = plan(&problem, &path, &mut Workspace::default()).expect("plan");
    for (i, point) in problem.points.iter().enumerate() {
        let [a, b, c] = point.force;
        let f = a * profile.u[i] + b * profile.x[i] + c;
        let limbs = inverse_kinematics(&params, &point.path.task[0]).expect("ik");
        let j0 = body_jacobians(&params, &limbs, Model::Paper).inverse_jacobian;
        let wider = ForceBounds {
            min: limits.force.min.add_scalar(-1e-6),
            max: limits.force.max.add_scalar(1e-6),
        };
        assert!(bounded(&j0, &f, &wider).is_ok(), "point {i}");
    }
    assert!(
        profile.active.iter().any(|a| a.class() == "force"),
        "{:?}",
        profile.active
    );
}

#[test]
fn the_jerk_limited_motion_keeps_every_limit_sampled_at_1_khz() {
    let program = cl(TILTED).expect("reads");
    let params = Params::paper();
    let settings = PlanSettings {
        geometry: GeometrySettings {
            tolerance: 50e-6,
            ..GeometrySettings::default()
        },
        jerk: JerkSettings {
            tip_jerk: 20.0,
            sample_time: 1e-3,
        },
        grid: Some(2000),
        ..PlanSettings::default()
    };
    let plan = plan_program(&program, &params, &settings).expect("plan");
    let samples = &plan.motion.samples;
    let (first, last) = (samples[0], samples[samples.len() - 1]);
    assert_eq!((first.s, first.speed, first.acceleration), (0.0, 0.0, 0.0));
    assert!((last.s - plan.path.length()).abs() < 1e-12);
    assert!(last.speed.abs() < 1e-12 && last.acceleration.abs() < 1e-9);
    // Stage (b) is no faster than stage (a)'s optimum.
    assert!(plan.motion.duration() >= plan.motion.maximal.duration());
    // The tip sampled at 1 kHz: its jerk by third differences.
    let tips: Vec<Vec3> = samples
        .iter()
        .map(|s| plan.path.sample(s.s).tip[0])
        .collect();
    let dt = 1e-3;
    let mut peak: Real = 0.0;
    for k in 1..tips.len() - 2 {
        let j = (tips[k + 2] - tips[k + 1] * 3.0 + tips[k] * 3.0 - tips[k - 1]) / (dt * dt * dt);
        peak = peak.max(j.norm());
    }
    assert!(peak <= 20.0 * 1.02, "tip jerk {peak} m/s³");
    // The feed and the forces of the model at every sample.
    let bounds = plan.problem.limits.force;
    for st in samples {
        let p = plan.path.sample(st.s);
        assert!(p.tip[1].norm() * st.speed <= 0.6 / 60.0 * (1.0 + 1e-6));
        let limbs = inverse_kinematics(&params, &p.task[0]).expect("ik");
        let bj = body_jacobians(&params, &limbs, Model::Paper);
        let xd = p.task[1] * st.speed;
        let xdd = p.task[2] * (st.speed * st.speed) + p.task[1] * st.acceleration;
        let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).expect("force");
        assert!(bounded(&bj.inverse_jacobian, &f, &bounds).is_ok());
    }
}

/// Samples of a plan's motion every millisecond: the tip (B frame) and the
/// model's task force at each, from the path and the path state alone.
fn tips_and_forces(
    plan: &pm_sim::path::Plan,
    params: &Params,
) -> Vec<(Vec3, pm_core::jacobian::InverseJacobian, TaskVector)> {
    plan.motion
        .samples
        .iter()
        .map(|st| {
            let p = plan.path.sample(st.s);
            let limbs = inverse_kinematics(params, &p.task[0]).expect("ik");
            let bj = body_jacobians(params, &limbs, Model::Paper);
            let xd = p.task[1] * st.speed;
            let xdd = p.task[2] * (st.speed * st.speed) + p.task[1] * st.acceleration;
            let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).expect("force");
            (p.tip[0], bj.inverse_jacobian, f)
        })
        .collect()
}

#[test]
fn where_the_forces_limit_the_feed_the_jerk_limited_motion_keeps_them_at_1_khz() {
    // FAST_TILT with tight, asymmetric bounds: stage (a) is force-limited
    // over a good part of the path, and stage (b) must keep to the same
    // bounds while it limits the tip jerk.
    let params = Params::paper();
    let bounds = ForceBounds {
        min: pm_core::JointVector::new(-300.0, -250.0, -300.0, 10.0),
        max: pm_core::JointVector::new(300.0, 350.0, 300.0, 320.0),
    };
    let jerk = 200.0;
    let settings = PlanSettings {
        geometry: GeometrySettings {
            tolerance: 200e-6,
            ..GeometrySettings::default()
        },
        limits: Limits {
            force: bounds,
            joint_speed: 20.0,
            tip_acceleration: Some(50.0),
            ..wide_limits()
        },
        jerk: JerkSettings {
            tip_jerk: jerk,
            sample_time: 1e-3,
        },
        grid: Some(800),
    };
    let plan = plan_program(&cl(FAST_TILT).expect("reads"), &params, &settings).expect("plan");
    let force_share = plan
        .motion
        .maximal
        .active
        .iter()
        .filter(|a| a.class() == "force")
        .count();
    assert!(force_share > 40, "{force_share} force-limited grid points");
    let samples = tips_and_forces(&plan, &params);
    // Within the bounds at every millisecond (1 mN for rounding), and
    // using them: somewhere no forces exist within bounds 10 % tighter.
    let tolerance = 1e-3;
    let wider = ForceBounds {
        min: bounds.min.add_scalar(-tolerance),
        max: bounds.max.add_scalar(tolerance),
    };
    let tighter = ForceBounds {
        min: bounds.min * 0.9,
        max: bounds.max * 0.9,
    };
    let mut near = 0;
    for (k, (_, j0, f)) in samples.iter().enumerate() {
        assert!(bounded(j0, f, &wider).is_ok(), "sample {k}: {f}");
        if bounded(j0, f, &tighter).is_err() {
            near += 1;
        }
    }
    assert!(near > 10, "{near} samples beyond 90 % of the bounds");
    // Between the samples too (a corner's slow-down can be narrower than
    // a millisecond's travel).
    forces_within_at_grid_crossings(&plan, &params, &wider);
    // The tip jerk by third differences of the sampled tip.
    let dt = 1e-3;
    let mut peak: Real = 0.0;
    for w in samples.windows(4) {
        let j = (w[3].0 - w[2].0 * 3.0 + w[1].0 * 3.0 - w[0].0) / (dt * dt * dt);
        peak = peak.max(j.norm());
    }
    assert!(peak <= jerk * 1.02, "tip jerk {peak} m/s³");
    assert!(
        peak >= jerk * 0.3,
        "tip jerk {peak} m/s³: the limit is never near"
    );
}

/// As the motion crosses each grid point (bisection in time on its state),
/// the model's forces exist within `bounds`.
fn forces_within_at_grid_crossings(
    plan: &pm_sim::path::Plan,
    params: &Params,
    bounds: &ForceBounds,
) {
    let m = &plan.motion;
    for s in &m.maximal.s {
        let k = m.samples.partition_point(|st| st.s < *s).max(1);
        let (mut a, mut b) = (m.samples[k - 1].t, m.samples[k.min(m.samples.len() - 1)].t);
        for _ in 0..50 {
            let mid = 0.5 * (a + b);
            if m.state(mid).s < *s {
                a = mid;
            } else {
                b = mid;
            }
        }
        let st = m.state(b);
        let p = plan.path.sample(st.s);
        let limbs = inverse_kinematics(params, &p.task[0]).expect("ik");
        let bj = body_jacobians(params, &limbs, Model::Paper);
        let xd = p.task[1] * st.speed;
        let xdd = p.task[2] * (st.speed * st.speed) + p.task[1] * st.acceleration;
        let f = task_force(&bj, &xd, &xdd, &Wrench::zero()).expect("force");
        assert!(
            bounded(&bj.inverse_jacobian, &f, bounds).is_ok(),
            "s = {s}: {f} at {} m/s",
            st.speed
        );
    }
}

#[test]
fn the_jerk_limited_motion_slows_down_for_corners_narrower_than_a_sample() {
    // examples/paths/fast_tilt.cl at 12 m/min with ±500 N and 20 m/s²: its
    // corners, blended within 5 µm, need a near stop in a few tens of µm,
    // less than a millisecond's travel at speed.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paths");
    let program = pm_sim::path::read_program(&root.join("fast_tilt.cl")).expect("reads");
    let params = Params::paper();
    let bounds = ForceBounds::symmetric(500.0);
    let settings = PlanSettings {
        limits: Limits {
            force: bounds,
            tip_acceleration: Some(20.0),
            ..Limits::default()
        },
        grid: Some(8000),
        ..PlanSettings::default()
    };
    let plan = plan_program(&program, &params, &settings).expect("plan");
    let wider = ForceBounds {
        min: bounds.min.add_scalar(-1e-3),
        max: bounds.max.add_scalar(1e-3),
    };
    forces_within_at_grid_crossings(&plan, &params, &wider);
}

#[test]
fn the_cli_plans_an_example_and_refuses_a_bad_program_before_any_output() {
    let exe = env!("CARGO_BIN_EXE_pm-sim");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let example = root.join("examples/paths/flank_wall.cl");
    let dir = tempfile::tempdir().expect("tempdir");
    let profile = dir.path().join("profile.csv");
    let out = std::process::Command::new(exe)
        .arg("path")
        .arg(&example)
        .arg("--plan-only")
        .arg("--profile-csv")
        .arg(&profile)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&profile).expect("profile");
    assert!(text.starts_with("s,feed_max,feed_programmed,limit,feed\n"));
    assert!(text.lines().count() > 100);
    // A program whose fourth point is far below the stroke: refused with
    // file, line and reason, exit status 1, and no recording is started.
    let bad = dir.path().join("bad.cl");
    std::fs::write(
        &bad,
        "MULTAX/ON\nFEDRAT/1000\nGOTO/0,0,0,0,0,1\nGOTO/10,0,0,0,0,1\nGOTO/10,0,300,0,0,1\n",
    )
    .expect("write");
    let mcap = dir.path().join("run.mcap");
    let out = std::process::Command::new(exe)
        .arg("path")
        .arg(&bad)
        .arg("--out")
        .arg(&mcap)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "{}:5: out of the head's workspace at path length",
            bad.display()
        )),
        "{stderr}"
    );
    assert!(!mcap.exists());
}

/// The project's Python (`PM_PYTHON`, else the workspace's `.venv`) if it
/// has `toppra`; `None` (the comparison is skipped) outside CI, a panic in
/// CI (`scripts/venv.sh` installs it there).
fn python_with_toppra() -> Option<std::path::PathBuf> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = std::env::var_os("PM_PYTHON")
        .map_or_else(|| root.join(".venv/bin/python"), std::path::PathBuf::from);
    let found = std::process::Command::new(&python)
        .args(["-c", "import toppra"])
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some(python);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{} has no toppra (scripts/venv.sh installs it), and CI=true requires this test to run",
        python.display()
    );
    eprintln!("skipped: {} has no toppra", python.display());
    None
}

#[test]
fn stage_a_takes_the_time_toppra_takes_on_the_same_problem() {
    let Some(python) = python_with_toppra() else {
        return;
    };
    // A fast tilting program at 0.2 m/s programmed, limbs at 0.6 m/s, tight
    // asymmetric force bounds: the feed, the joint speeds and the forces
    // each limit somewhere; no tip acceleration limit (toppra has the same
    // three constraints, nothing else).
    let program = cl(&FAST_TILT.replace("FEDRAT/300000", "FEDRAT/12000")).expect("reads");
    let geometry = GeometrySettings {
        tolerance: 200e-6,
        ..GeometrySettings::default()
    };
    let path = SmoothPath::new(&program, &geometry, 1000).expect("path");
    let params = Params::paper();
    let bounds = ForceBounds {
        min: pm_core::JointVector::new(-300.0, -250.0, -300.0, 10.0),
        max: pm_core::JointVector::new(300.0, 350.0, 300.0, 320.0),
    };
    let limits = Limits {
        force: bounds,
        joint_speed: 0.6,
        tip_acceleration: None,
        friction: None,
        stroke_margin: 0.005,
        feed_scale: 1.0,
    };
    let started = std::time::Instant::now();
    let problem = Problem::new(&path, &params, &limits, 1000).expect("problem");
    let built = started.elapsed();
    let profile = plan(&problem, &path, &mut Workspace::default()).expect("plan");
    let planned = started.elapsed();
    let classes: std::collections::BTreeSet<_> = profile.active.iter().map(|a| a.class()).collect();
    for class in ["feed", "joint_speed", "force"] {
        assert!(classes.contains(class), "{classes:?}");
    }
    // The problem from pm-core directly (not the planner's rows).
    let rows = |v: &[Real]| v.to_vec();
    let mut data = serde_json::Map::new();
    let mut put = |k: &str, v: serde_json::Value| {
        data.insert(k.to_owned(), v);
    };
    let (mut task, mut task1, mut task2, mut limbs1, mut tip1) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut j0s, mut mass, mut rest, mut along) = (vec![], vec![], vec![], vec![]);
    for point in &problem.points {
        let [x, x1, x2] = point.path.task;
        let limbs = inverse_kinematics(&params, &x).expect("ik");
        let bj = body_jacobians(&params, &limbs, Model::Paper);
        let j0 = bj.inverse_jacobian;
        let zero = TaskVector::zeros();
        task.push(rows(x.as_slice()));
        task1.push(rows(x1.as_slice()));
        task2.push(rows(x2.as_slice()));
        limbs1.push(rows((j0 * x1).as_slice()));
        tip1.push(point.path.tip[1].norm());
        j0s.push(
            (0..4)
                .map(|i| vec![j0[(i, 0)], j0[(i, 1)], j0[(i, 2)]])
                .collect::<Vec<_>>(),
        );
        let m = pm_core::dynamics::mass_matrix(&bj);
        mass.push(
            (0..3)
                .map(|i| vec![m[(i, 0)], m[(i, 1)], m[(i, 2)]])
                .collect::<Vec<_>>(),
        );
        let wrench = Wrench::zero();
        rest.push(rows(
            task_force(&bj, &zero, &zero, &wrench)
                .expect("f")
                .as_slice(),
        ));
        along.push(rows(
            task_force(&bj, &x1, &x2, &wrench).expect("f").as_slice(),
        ));
    }
    put("s", serde_json::json!(profile.s));
    put("task", serde_json::json!(task));
    put("task_d1", serde_json::json!(task1));
    put("task_d2", serde_json::json!(task2));
    put("limbs_d1", serde_json::json!(limbs1));
    put("tip_d1_norm", serde_json::json!(tip1));
    put("j0", serde_json::json!(j0s));
    put("mass", serde_json::json!(mass));
    put("force_rest", serde_json::json!(rest));
    put("force_along", serde_json::json!(along));
    put("bounds_min", serde_json::json!(bounds.min.as_slice()));
    put("bounds_max", serde_json::json!(bounds.max.as_slice()));
    put("joint_speed", serde_json::json!(limits.joint_speed));
    put("feed", serde_json::json!(path.feed_at(0.0)));
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("problem.json");
    std::fs::write(&file, serde_json::Value::Object(data).to_string()).expect("write");
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/paths/toppra_compare.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(&file)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let answer: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let theirs = answer["duration"]
        .as_f64()
        .expect("toppra found a parametrisation");
    let ours = profile.duration();
    eprintln!(
        "stage (a) {ours:.6} s, toppra {theirs:.6} s ({:+.4} %); 1000 points: ours {:.2} ms \
         (constraints {:.2} ms), toppra's compute_parameterization {:.2} ms",
        (ours / theirs - 1.0) * 100.0,
        planned.as_secs_f64() * 1e3,
        built.as_secs_f64() * 1e3,
        answer["time_ms"].as_f64().unwrap_or(Real::NAN)
    );
    assert!(
        (ours / theirs - 1.0).abs() <= 0.01,
        "ours {ours} s, toppra {theirs} s"
    );
}

/// The distance from `q` to the smoothed tip path within `window` of path
/// length around `s`, by brute force: the polyline through the path every
/// `step` (its chords are within `step² κ / 8` of the curve).
fn brute_contour(path: &SmoothPath, q: &Vec3, s: Real, window: Real, step: Real) -> Real {
    let (lo, hi) = ((s - window).max(0.0), (s + window).min(path.length()));
    let n = ((hi - lo) / step).ceil() as usize;
    let tips: Vec<Vec3> = (0..=n)
        .map(|k| path.sample(lo + (hi - lo) * k as Real / n as Real).tip[0])
        .collect();
    tips.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let u = ((q - w[0]).dot(&d) / d.norm_squared().max(1e-300)).clamp(0.0, 1.0);
            (w[0] + d * u - q).norm()
        })
        .fold(Real::INFINITY, Real::min)
}

#[test]
fn the_cam_examples_run_on_the_realistic_plant_within_10_um_of_contour() {
    use pm_sim::params_file::ParamsFile;
    use pm_sim::path::run::{CONTOUR_WINDOW, FeedRun, machine_limits, path_scenario, run_plan};
    use pm_sim::sweep::{Controller, PresetName};
    // The controller's params file: the model and the realistic plant's
    // friction (the values `pm-sim identify` recovers to 1e-4).
    let dir = tempfile::tempdir().expect("tempdir");
    let plant = path_scenario(Controller::Bpnn, PresetName::Realistic, None, 1).expect("scenario");
    let file = ParamsFile {
        friction: [plant.plant.friction.limb(); 4],
        ..ParamsFile::of(Params::paper())
    };
    let params_path = dir.path().join("params.toml");
    file.write(&params_path).expect("write");
    let scenario = path_scenario(
        Controller::Bpnn,
        PresetName::Realistic,
        params_path.to_str(),
        1,
    )
    .expect("scenario");
    let (params, limits) = machine_limits(Some(&file), Limits::default());
    assert!(limits.friction.is_some());
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paths");
    for name in ["flank_wall.cl", "flowline.cl"] {
        let program = pm_sim::path::read_program(&root.join(name)).expect("reads");
        let settings = PlanSettings {
            limits,
            ..PlanSettings::default()
        };
        let plan = plan_program(&program, &params, &settings).expect("plans");
        let run = run_plan(&scenario, &plan, &FeedRun::default(), |_, _| {}).expect("runs");
        let r = &run.report;
        eprintln!(
            "{name}: cycle {:.3} s (stage (a) {:.3} s), contour RMS {:.2} µm, max {:.2} µm, \
             tracking max {:.2} µm, peak forces {:.0?} N, tip jerk {:.1} of {:.0} m/s³",
            r.cycle_time,
            r.duration_optimal,
            r.contour_rms * 1e6,
            r.contour_max * 1e6,
            r.tracking_max * 1e6,
            r.peak_force,
            r.tip_jerk[0],
            r.tip_jerk[1]
        );
        assert!(r.completed);
        assert!(r.contour_max <= 10e-6, "{name}: {} µm", r.contour_max * 1e6);
        assert!(r.tip_jerk[0] <= r.tip_jerk[1] * (1.0 + 1e-6));
        for (i, peak) in r.peak_force.iter().enumerate() {
            assert!(*peak <= r.force_bound[i], "limb {}: {peak} N", i + 1);
        }
        // The contour against a brute-force search every 100th sample (1 µm
        // chords: within 2·10⁻¹⁰ m of the curve for radii down to 0.6 mm);
        // it is never more than the tracking error (the reference point is
        // in the window).
        for p in run.points.iter().step_by(100) {
            let q = Vec3::from(p.tip);
            let brute = brute_contour(&plan.path, &q, p.s, CONTOUR_WINDOW, 1e-6);
            assert!(
                (p.contour - brute).abs() <= 1e-9,
                "{name} t = {}: {} vs {brute}",
                p.t,
                p.contour
            );
            assert!(p.contour <= p.tracking + 1e-12);
        }
    }
}

#[test]
fn the_recording_has_the_axes_on_the_runs_time_base_and_they_close_the_tip() {
    // `pm-sim path --out --csv` on the flank wall: `/path` has a message
    // per sample, on the time base of `/tcp`, equal to the CSV's columns;
    // and the split closes (SPEC §8): the head's reference tip (`/tcp`,
    // from the reference pose X_d) plus the X/Y axes (`/path`) is the
    // programmed path's tip (the CSV's `tip_d`, from the smoothed path),
    // two computations that meet only in the split.
    let exe = env!("CARGO_BIN_EXE_pm-sim");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = tempfile::tempdir().expect("tempdir");
    let (mcap, csv) = (dir.path().join("run.mcap"), dir.path().join("run.csv"));
    let out = std::process::Command::new(exe)
        .arg("path")
        .arg(root.join("examples/paths/flank_wall.cl"))
        .arg("--out")
        .arg(&mcap)
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rec = pm_sim::recording::Recording::read(&mcap).expect("the recording reads");
    let text = std::fs::read_to_string(&csv).expect("csv");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect())
        .collect();
    assert!(rows.len() > 5000, "{} samples", rows.len());
    assert_eq!(rec.path.len(), rows.len());
    assert_eq!(rec.tcp.len(), rows.len());
    let mut worst: f64 = 0.0;
    for ((p, tcp), row) in rec.path.iter().zip(&rec.tcp).zip(&rows) {
        assert_eq!(p.t, tcp.t);
        assert_eq!(
            [p.t, p.s, p.feed, p.axis_x, p.axis_y, p.tracking, p.contour],
            [row[0], row[1], row[2], row[3], row[4], row[11], row[12]]
        );
        let closed = [tcp.x_d + p.axis_x, tcp.y_d + p.axis_y, tcp.z_d];
        for (c, d) in closed.iter().zip(&row[8..11]) {
            worst = worst.max((c - d).abs());
        }
    }
    eprintln!("head tip + axes against the path's tip: within {worst:.1e} m");
    assert!(worst < 1e-9, "{worst:e}");
}
