//! The run report: one self-contained, printable HTML file of one or more sweep runs
//! (`thrustlab report RUN_DIR…`, `GET /api/runs/{id}/report`). For each run: the
//! propeller, motor and stand; the air; the plan and limits; the per-step table with power
//! and efficiency; thrust, torque, power and efficiency against speed and against command
//! with the fitted models and their 95 % bands (inline SVG); the identified constants with
//! their intervals; the diagnostics in plain words; and the exports for PX4, ArduPilot,
//! Gazebo, RotorPy and gym-pybullet-drones. The content comes from identify (import, fits,
//! performance, plots, exports) and the run's `run.json`; the template is web's.

use std::path::{Path, PathBuf};

use identify::dataset::{Dataset, Direction};
use identify::export::{ExportInput, Source, Vehicle, export_all};
use identify::fit::Estimate;
use identify::fit::motor_fit::symbol;
use identify::fit::propeller_fit::{OriginFit, PropellerFit};
use identify::import::{ImportError, ImportOptions, load};
use identify::params::{MotorConstants, PropellerParams};
use identify::performance::Performance;
use identify::plot::{Chart, PlotError, Series, THRUST, TORQUE, fit_chart};
use identify::report::{Analysis, PropellerReport, analyse, build, describe_difference, entry};
use identify::units::{M_PER_INCH, N_PER_GF, rad_s_to_rpm};
use stand_driver::runfile::RunMeta;
use web::report::{ExportView, Fact, Figure, ReportView, RunView, Table};

/// Size of the report's figures, px.
const FIGURE: (u32, u32) = (720, 480);

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// No runs given.
    #[error("no runs to report on: give at least one run directory")]
    NoRuns,
    /// A run could not be imported.
    #[error(transparent)]
    Import(#[from] ImportError),
    /// A run has no thrust to fit.
    #[error("{0}: no propeller to report on: the data have fewer than two steps with thrust")]
    NoThrust(String),
    /// A fit failed.
    #[error("{file}: {source}")]
    Fit {
        /// The run.
        file: String,
        /// The fit's error.
        source: identify::fit::FitError,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The template failed.
    #[error(transparent)]
    Render(#[from] web::Error),
}

/// What a report is made with besides the runs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReportOptions {
    /// The vehicle, for the exports' hover values.
    pub vehicle: Option<Vehicle>,
}

/// One run, read.
struct Run {
    dir: PathBuf,
    meta: Option<RunMeta>,
    analysis: Analysis,
}

fn read_run(path: &Path) -> Result<Run, ReportError> {
    let ds = load(path, &ImportOptions::default())?;
    let dir = if path.is_dir() {
        path.to_owned()
    } else {
        path.parent().map(Path::to_owned).unwrap_or_default()
    };
    let meta = std::fs::read_to_string(dir.join(stand_driver::runfile::RUN_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<RunMeta>(&t).ok());
    let source = ds.meta.source.clone();
    let analysis = analyse(ds, None).map_err(|source_err| ReportError::Fit {
        file: source.clone(),
        source: source_err,
    })?;
    if analysis.propeller.is_none() {
        return Err(ReportError::NoThrust(source));
    }
    Ok(Run {
        dir,
        meta,
        analysis,
    })
}

/// The report of the runs at `paths` (run directories, or any data file identify reads).
pub fn build_report(paths: &[PathBuf], opts: &ReportOptions) -> Result<String, ReportError> {
    if paths.is_empty() {
        return Err(ReportError::NoRuns);
    }
    let runs: Vec<Run> = paths
        .iter()
        .map(|p| read_run(p))
        .collect::<Result<_, _>>()?;
    let analyses: Vec<Analysis> = runs.iter().map(|r| r.analysis.clone()).collect();
    let combined = build(&analyses, None);
    let mut views = Vec::with_capacity(runs.len());
    for r in &runs {
        views.push(run_view(r, opts)?);
    }
    let names: Vec<String> = runs.iter().map(|r| r.analysis.dataset.name()).collect();
    let comparisons = combined
        .comparisons
        .iter()
        .map(|c| {
            format!(
                "{}: {}",
                describe_difference(c),
                if c.significant {
                    "a real difference"
                } else {
                    "not distinguishable with these data"
                }
            )
        })
        .collect();
    let view = ReportView {
        title: format!("thrustlab report: {}", names.join(", ")),
        generated: format!(
            "Made by thrustlab {} on {} from {}",
            env!("CARGO_PKG_VERSION"),
            crate::storage::rfc3339_now(),
            runs.iter()
                .map(|r| r.dir.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        summary: "Static thrust-bench results: each step's means, the propeller's thrust and torque constants (F = C_th n², Q = C_q n², least squares through the origin with 95 % intervals), the motor constants the data support, power and efficiency with RCbenchmark's meanings, and the constants written for PX4, ArduPilot, Gazebo, RotorPy and gym-pybullet-drones. Speeds in r/min, thrust in N (and gf), torque in N·m, power in W.".to_owned(),
        runs: views,
        comparisons,
    };
    Ok(web::render_report(&view)?)
}

/// `v` with `digits` significant digits, or `–` when absent.
fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => {
            let a = x.abs();
            if a != 0.0 && !(1e-3..1e6).contains(&a) {
                format!("{x:.prec$e}", prec = digits.saturating_sub(1))
            } else {
                let int_digits = if a >= 1.0 {
                    a.log10().floor() as usize + 1
                } else {
                    0
                };
                format!("{x:.prec$}", prec = digits.saturating_sub(int_digits))
            }
        }
        _ => "–".to_owned(),
    }
}

fn setup(r: &Run) -> Vec<Fact> {
    let m = &r.analysis.dataset.meta;
    let mut f = vec![Fact::new("Propeller", r.analysis.dataset.name())];
    if let Some(d) = m.diameter_m {
        f.push(Fact::new(
            "Diameter",
            format!("{d:.4} m ({:.1} in)", d / M_PER_INCH),
        ));
    }
    if let Some(p) = m.pitch_m {
        f.push(Fact::new(
            "Pitch",
            format!("{p:.4} m ({:.1} in)", p / M_PER_INCH),
        ));
    }
    f.push(Fact::new(
        "Motor",
        m.motor.clone().unwrap_or_else(|| "not recorded".into()),
    ));
    if let Some(pp) = m.pole_pairs {
        f.push(Fact::new(
            "Pole pairs",
            format!("{pp} ({} magnets)", 2 * pp),
        ));
    }
    if let Some(meta) = &r.meta {
        let esc = &meta.esc_info;
        let mut e = esc.kind.clone();
        if let Some(hw) = &esc.hw_name {
            e.push_str(&format!(", {hw}"));
        }
        if let Some(fw) = &esc.firmware {
            e.push_str(&format!(", firmware {fw}"));
        }
        f.push(Fact::new("ESC", e));
        if let Some(b) = &esc.rig_board {
            f.push(Fact::new("Rig board", b.clone()));
        }
        f.push(Fact::new(
            "Rig / ESC address",
            format!("{} / {}", meta.rig, meta.esc),
        ));
        f.push(Fact::new(
            "Recorded by",
            format!("thrustlab {}", meta.software_version),
        ));
    }
    f.push(Fact::new("Data", format!("{:?} ({})", m.format, m.source)));
    f
}

fn conditions(r: &Run) -> Vec<Fact> {
    let m = &r.analysis.dataset.meta;
    let mut f = Vec::new();
    match &r.meta {
        Some(meta) => {
            f.push(Fact::new(
                "Air temperature",
                format!("{:.1} °C", meta.air.temperature_c),
            ));
            f.push(Fact::new(
                "Air pressure",
                format!("{:.0} Pa", meta.air.pressure_pa),
            ));
            f.push(Fact::new(
                "Air density",
                format!("{:.4} kg/m³ (dry air, ideal gas)", meta.air.density_kg_m3),
            ));
            f.push(Fact::new("Started", meta.started.clone()));
            f.push(Fact::new(
                "Finished",
                meta.finished
                    .clone()
                    .unwrap_or_else(|| "not recorded".into()),
            ));
            f.push(Fact::new("Outcome", outcome(&meta.outcome)));
            f.push(Fact::new(
                "Recorded",
                format!("{} steps, {} samples", meta.steps_completed, meta.samples),
            ));
            if let Some(seed) = meta.seed {
                f.push(Fact::new("Virtual rig seed", seed.to_string()));
            }
        }
        None => match m.rho() {
            Some(rho) => f.push(Fact::new("Air density", format!("{rho:.4} kg/m³"))),
            None => f.push(Fact::new(
                "Air density",
                "not recorded: 1.225 kg/m³ (sea-level standard air) assumed for C_T",
            )),
        },
    }
    f
}

fn outcome(o: &stand_driver::runfile::Outcome) -> String {
    use stand_driver::runfile::Outcome as O;
    match o {
        O::Running => "still running, or stopped before it could say (killed)".into(),
        O::Completed => "completed: every step done".into(),
        O::CutOff { message, .. } => format!("cut off: {message}"),
        other => other.describe(),
    }
}

fn plan(r: &Run) -> Vec<Fact> {
    use stand_driver::sweep::plan::{CommandUnit, Shape};
    let Some(meta) = &r.meta else {
        return Vec::new();
    };
    let p = &meta.plan;
    let cmd = |v: f64| match p.unit {
        CommandUnit::Duty => format!("{:.1} %", 100.0 * v),
        CommandUnit::ThrottleUs => format!("{v:.0} µs"),
    };
    let shape = match &p.shape {
        Shape::Steps { from, to, count } => {
            format!("{count} steps from {} to {}", cmd(*from), cmd(*to))
        }
        Shape::List { values } => format!(
            "{} steps: {}",
            values.len(),
            values
                .iter()
                .map(|v| cmd(*v))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Shape::Ramp {
            from,
            to,
            duration_s,
            bins,
        } => format!(
            "a ramp from {} to {} over {duration_s} s, summarised in {bins} windows",
            cmd(*from),
            cmd(*to)
        ),
    };
    let l = &meta.limits;
    vec![
        Fact::new(
            "Command",
            match p.unit {
                CommandUnit::Duty => "ESC duty (VESC)",
                CommandUnit::ThrottleUs => "ESC throttle pulse (PWM)",
            },
        ),
        Fact::new("Steps", shape),
        Fact::new(
            "Per step",
            format!(
                "settle {} s, measure {} s, cool down {} s",
                p.settle_s, p.measure_s, p.cooldown_s
            ),
        ),
        Fact::new(
            "Slew limit",
            // The plan may ask for less than the bench's limit; only an identification
            // sweep goes without it.
            if meta.unslewed {
                "none: an identification sweep (commands step at once)".to_owned()
            } else {
                match p.slew_per_s {
                    Some(s) if s < l.max_slew_per_s => format!("{} per s (the plan's)", cmd(s)),
                    _ => format!("{} per s (the bench's limit)", cmd(l.max_slew_per_s)),
                }
            },
        ),
        Fact::new(
            "Order",
            format!(
                "{}{}",
                if p.up_down {
                    "up, then back down"
                } else {
                    "up"
                },
                if p.repeats > 1 {
                    format!(", {} times", p.repeats)
                } else {
                    String::new()
                }
            ),
        ),
        Fact::new(
            "Limits in force",
            format!(
                "battery current ≤ {} A, voltage {}–{} V, speed ≤ {} r/min, thrust ≤ {} N, torque ≤ {} N·m, temperature ≤ {} °C, vibration ≤ {} m/s², telemetry silence ≤ {} s",
                l.max_current_a,
                l.min_voltage_v,
                l.max_voltage_v,
                l.max_speed_rpm,
                l.max_thrust_n,
                l.max_torque_nm,
                l.max_temperature_c,
                l.max_vibration_m_s2,
                l.link_timeout_s
            ),
        ),
    ]
}

fn steps_table(ds: &Dataset, perf: &[Performance]) -> Table {
    let header = [
        "step",
        "direction",
        "command (%)",
        "speed (r/min)",
        "thrust (N)",
        "thrust (gf)",
        "torque (N·m)",
        "battery voltage (V)",
        "battery current (A)",
        "motor current (A)",
        "electrical power (W)",
        "mechanical power (W)",
        "motor + ESC efficiency (%)",
        "propeller efficiency (gf/W)",
        "overall efficiency (gf/W)",
    ]
    .map(str::to_owned)
    .to_vec();
    let rows = ds
        .points
        .iter()
        .zip(perf)
        .map(|(p, q)| {
            let e = &q.efficiency;
            vec![
                p.step.to_string(),
                match p.direction {
                    Direction::Up => "up",
                    Direction::Down => "down",
                    Direction::Unknown => "",
                }
                .to_owned(),
                num(p.command().map(|u| 100.0 * u), 3),
                num(Some(rad_s_to_rpm(p.speed_rad_s)), 4),
                num(p.thrust_n, 4),
                num(p.thrust_n.map(|f| f / N_PER_GF), 4),
                num(p.torque_nm, 3),
                num(p.battery_voltage_v, 4),
                num(p.battery_current_a, 3),
                num(p.motor_current_a, 3),
                num(q.electrical_power_w, 4),
                num(q.mechanical_power_w, 4),
                num(e.motor.map(|m| 100.0 * m), 3),
                num(e.propeller_n_per_w.map(|x| x / N_PER_GF), 3),
                num(e.overall_n_per_w.map(|x| x / N_PER_GF), 3),
            ]
        })
        .collect();
    Table { header, rows }
}

fn estimate_row(name: &str, e: &Estimate, unit: &str) -> Vec<String> {
    vec![
        name.to_owned(),
        num(Some(e.value), 5),
        num(Some(e.std_err), 2),
        format!("{} … {}", num(Some(e.ci95[0]), 5), num(Some(e.ci95[1]), 5)),
        unit.to_owned(),
    ]
}

fn constants_table(e: &PropellerReport) -> Table {
    let q = |x: &identify::report::Quantity| Estimate {
        value: x.value,
        std_err: x.std_err,
        ci95: x.ci95,
    };
    let p = &e.propeller;
    let mut rows = vec![
        estimate_row("Thrust constant C_th", &q(&p.c_th), "N/(r/min)²"),
        estimate_row("Thrust constant k_T", &q(&p.k_t), "N/(rad/s)²"),
    ];
    if let (Some(c), Some(k)) = (&p.c_q, &p.k_q) {
        rows.push(estimate_row("Torque constant C_q", &q(c), "N·m/(r/min)²"));
        rows.push(estimate_row("Torque constant k_Q", &q(k), "N·m/(rad/s)²"));
    }
    if let Some(d) = &p.dimensionless {
        let rho = if d.rho_assumed {
            format!("1 (ρ = {} kg/m³ assumed)", d.rho_kg_m3)
        } else {
            format!("1 (ρ = {:.4} kg/m³)", d.rho_kg_m3)
        };
        rows.push(estimate_row(
            "Thrust coefficient C_T = F/(ρ n² D⁴)",
            &d.ct,
            &rho,
        ));
        if let Some(cp) = &d.cp {
            rows.push(estimate_row("Power coefficient C_P = P/(ρ n³ D⁵)", cp, "1"));
        }
        if let Some(fm) = d.figure_of_merit {
            rows.push(vec![
                "Figure of merit C_T^1.5/(√2 C_P)".into(),
                num(Some(fm), 3),
                "".into(),
                "".into(),
                "1".into(),
            ]);
        }
    }
    let m = &e.motor;
    let motor = [
        ("Armature resistance R_a", &m.r_a, "Ω"),
        ("Back-EMF constant K_e", &m.k_e, "V·s/rad"),
        ("Velocity constant Kv", &m.kv_rpm_per_v, "r/min/V"),
        ("Torque constant K_t", &m.k_t, "N·m/A"),
        ("No-load current I₀", &m.i_0, "A"),
    ];
    for (name, est, unit) in motor {
        if let Some(x) = est {
            rows.push(estimate_row(name, x, unit));
        }
    }
    if let Some(d) = &m.dynamic {
        let names = [
            ("j", "Rotor + propeller inertia J", "kg·m²"),
            ("b", "Viscous friction B", "N·m·s/rad"),
            ("t_f", "Coulomb friction T_f", "N·m"),
            ("l_a", "Armature inductance L_a", "H"),
        ];
        for (key, name, unit) in names {
            if let Some(x) = d.get(key) {
                rows.push(estimate_row(name, &x, unit));
            }
        }
        rows.push(vec![
            "Mechanical time constant J R_a/(K_e K_t)".into(),
            num(Some(d.mechanical_time_constant_s * 1e3), 4),
            "".into(),
            "".into(),
            "ms".into(),
        ]);
    }
    Table {
        header: ["constant", "value", "std. error", "95 % interval", "unit"]
            .map(str::to_owned)
            .to_vec(),
        rows,
    }
}

fn diagnostics(e: &PropellerReport) -> Vec<String> {
    let mut d = vec![
        format!(
            "{} points from {:.0} to {:.0} r/min; thrust fit R² = {:.5} (through the origin), RMSE {:.4} N, largest error {:.4} N.",
            e.fit.thrust.n,
            e.propeller.speed_range_rpm[0],
            e.propeller.speed_range_rpm[1],
            e.fit.r2,
            e.fit.thrust.rmse,
            e.fit.thrust.max_abs_error
        ),
        format!("Thrust: {}.", e.diagnostics.thrust.verdict),
    ];
    if let Some(t) = &e.diagnostics.torque {
        d.push(format!("Torque: {}.", t.verdict));
    }
    if let Some(h) = &e.hysteresis {
        d.push(format!(
            "Up against down: C_th differs by {:.3e} N/(r/min)² (95 % interval {:.3e} … {:.3e}): {}.",
            h.difference.value,
            h.difference.ci95[0],
            h.difference.ci95[1],
            if h.significant { "the sweep direction matters (hysteresis, heating or drift)" } else { "no hysteresis the data can show" }
        ));
    }
    if let Some(a) = &e.repeats {
        d.push(format!(
            "{} repeats {} (F = {:.2}, p = {:.3}).",
            a.per_group.len(),
            if a.agree {
                "agree"
            } else {
                "disagree: something changed between them"
            },
            a.f_statistic,
            a.p_value
        ));
    }
    if let Some(c) = &e.throttle_curve {
        d.push(format!(
            "Thrust against command follows T = T₁[(1 − f)u + f u²] with f = {:.3} ± {:.3} and T₁ = {:.2} N at full command (RMSE {:.3} N over {} steps).",
            c.factor.value, c.factor.std_err, c.thrust_at_top_n.value, c.rmse_n, c.n
        ));
    }
    for n in &e.not_identifiable {
        d.push(format!(
            "{} not identified: {}.",
            symbol(&n.parameter),
            n.reason
        ));
    }
    d.extend(e.notes.iter().map(|n| format!("Note: {n}.")));
    d
}

/// The SVG of `chart` for inline use (the namespace attribute is implied in HTML).
fn inline(chart: &Chart) -> Result<String, PlotError> {
    Ok(chart
        .to_svg(FIGURE)?
        .replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1))
}

/// `f(ω)` on a grid from 0 to 5 % beyond the fastest point, as (r/min, y).
fn over_speed(fit: &OriginFit, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    let top = fit.speeds_rad_s.last().copied().unwrap_or(1.0) * 1.05;
    (0..=60)
        .map(|i| {
            let w = top * f64::from(i) / 60.0;
            (rad_s_to_rpm(w), f(w))
        })
        .collect()
}

/// The x axis of a chart of measured points.
#[derive(Clone, Copy)]
enum Axis {
    /// Speed, r/min.
    Speed,
    /// Command, %.
    Command,
}

/// A measured quantity of a step: legend, colour, value.
type Measure = (&'static str, usize, fn(&Performance) -> Option<f64>);

const POWER: [Measure; 2] = [
    ("electrical (battery side)", 0, |p| p.electrical_power_w),
    ("mechanical (shaft)", 2, |p| p.mechanical_power_w),
];
const EFFICIENCY: [Measure; 2] = [
    ("overall: thrust / electrical power", 0, |p| {
        p.efficiency.overall_n_per_w.map(|x| x / N_PER_GF)
    }),
    ("propeller: thrust / mechanical power", 2, |p| {
        p.efficiency.propeller_n_per_w.map(|x| x / N_PER_GF)
    }),
];
const THRUST_POINTS: [Measure; 1] = [("measured", 0, |p| p.thrust_n)];

/// The steps' `measures` against `axis`.
fn measured_chart(
    name: &str,
    perf: &[Performance],
    axis: Axis,
    what: &str,
    y_label: &str,
    measures: &[Measure],
) -> Chart {
    let (x_name, x_label) = match axis {
        Axis::Speed => ("speed", "speed (r/min)"),
        Axis::Command => ("command", "command (%)"),
    };
    let x = |p: &Performance| match axis {
        Axis::Speed => Some(rad_s_to_rpm(p.speed_rad_s)),
        Axis::Command => p.command.map(|u| 100.0 * u),
    };
    measures.iter().fold(
        Chart::new(&format!("{name}: {what} vs {x_name}"), x_label, y_label),
        |chart, (label, colour, y)| {
            chart.with(Series::points(
                label,
                *colour,
                perf.iter().filter_map(|p| Some((x(p)?, y(p)?))).collect(),
            ))
        },
    )
}

fn figures(
    name: &str,
    f: &PropellerFit,
    perf: &[Performance],
    e: &PropellerReport,
) -> Result<Vec<Figure>, PlotError> {
    let mut out = vec![Figure {
        caption: format!(
            "Thrust against speed: measured step means, the fit F = C_th n² and its 95 % confidence band ({})",
            name
        ),
        svg: inline(&fit_chart(name, &f.thrust, THRUST))?,
    }];
    if let Some(t) = &f.torque {
        out.push(Figure {
            caption: "Torque against speed: measured, the fit Q = C_q n² and its 95 % band".into(),
            svg: inline(&fit_chart(name, t, TORQUE))?,
        });
    }
    let mut power = measured_chart(name, perf, Axis::Speed, "power", "power (W)", &POWER);
    if let Some(t) = &f.torque {
        power = power
            .with(Series::band(
                "model 95 % band",
                2,
                over_speed(t, |w| t.k.ci95[1] * w.powi(3)),
                over_speed(t, |w| t.k.ci95[0] * w.powi(3)),
            ))
            .with(Series::line(
                "model P = k_Q ω³",
                2,
                over_speed(t, |w| t.k.value * w.powi(3)),
            ));
    }
    out.push(Figure {
        caption: "Electrical and mechanical power against speed, with the propeller's P = k_Q ω³ and its band".into(),
        svg: inline(&power)?,
    });
    let mut eff = measured_chart(
        name,
        perf,
        Axis::Speed,
        "efficiency",
        "efficiency (gf/W)",
        &EFFICIENCY,
    );
    if let Some(t) = &f.torque {
        let (kt, kq) = (&f.thrust.k, &t.k);
        // F/P_m = k_T ω² / (k_Q ω³) = (k_T/k_Q)/ω, from a tenth of the fastest speed up.
        let model = |k: f64| {
            move |w: f64| {
                if w > 0.1 * t.speeds_rad_s.last().copied().unwrap_or(1.0) {
                    k / w / N_PER_GF
                } else {
                    f64::NAN
                }
            }
        };
        eff = eff
            .with(Series::band(
                "model band (from the 95 % intervals of k_T and k_Q)",
                2,
                over_speed(t, model(kt.ci95[1] / kq.ci95[0])),
                over_speed(t, model(kt.ci95[0] / kq.ci95[1])),
            ))
            .with(Series::line(
                "model (k_T/k_Q)/ω",
                2,
                over_speed(t, model(kt.value / kq.value)),
            ));
    }
    out.push(Figure {
        caption: "Efficiency against speed (RCbenchmark's overall and propeller efficiencies), with the propeller model and its band".into(),
        svg: inline(&eff)?,
    });
    if let Some(c) = &e.throttle_curve {
        let grid: Vec<f64> = (0..=50).map(|i| f64::from(i) / 50.0).collect();
        let thrust = measured_chart(
            name,
            perf,
            Axis::Command,
            "thrust",
            "thrust (N)",
            &THRUST_POINTS,
        )
        .with(Series::line(
            &format!("T = T₁[(1 − f)u + f u²], f = {:.3}", c.factor.value),
            1,
            grid.iter().map(|&u| (100.0 * u, c.thrust(u))).collect(),
        ));
        let figures = [
            (
                "Thrust against the command, with the throttle curve PX4's THR_MDL_FAC describes",
                thrust,
            ),
            (
                "Electrical and mechanical power against the command",
                measured_chart(name, perf, Axis::Command, "power", "power (W)", &POWER),
            ),
            (
                "Overall and propeller efficiency against the command",
                measured_chart(
                    name,
                    perf,
                    Axis::Command,
                    "efficiency",
                    "efficiency (gf/W)",
                    &EFFICIENCY,
                ),
            ),
        ];
        for (caption, chart) in figures {
            out.push(Figure {
                caption: caption.into(),
                svg: inline(&chart)?,
            });
        }
    }
    Ok(out)
}

fn exports(r: &Run, opts: &ReportOptions) -> Vec<ExportView> {
    let a = &r.analysis;
    let Some(prop) = a.identified_propeller() else {
        return Vec::new();
    };
    let Some(fit) = a.propeller.as_ref() else {
        return Vec::new();
    };
    let params = PropellerParams::new(
        prop,
        fit.thrust.k,
        fit.torque.as_ref().map(|t| t.k),
        Some(MotorConstants::from_fit(
            &a.motor,
            a.dataset.meta.pole_pairs,
        )),
        vec![a.dataset.meta.source.clone()],
    );
    let source = Source::from_params(&params, None);
    let input = ExportInput {
        source: &source,
        run: Some(&a.dataset),
        vehicle: opts.vehicle,
    };
    identify::export::Target::ALL
        .iter()
        .zip(export_all(&input))
        .map(|(t, e)| match e {
            Ok(e) => ExportView {
                title: t.title().to_owned(),
                file_name: e.file_name,
                text: e.text,
                refused: None,
            },
            Err(err) => ExportView {
                title: t.title().to_owned(),
                file_name: format!("{}.{}", a.dataset.name(), t.extension()),
                text: String::new(),
                refused: Some(err.to_string()),
            },
        })
        .collect()
}

fn run_view(r: &Run, opts: &ReportOptions) -> Result<RunView, ReportError> {
    let a = &r.analysis;
    let name = a.dataset.name();
    let source = a.dataset.meta.source.clone();
    let f = a
        .propeller
        .as_ref()
        .ok_or_else(|| ReportError::NoThrust(source.clone()))?;
    let e = entry(a, None).ok_or_else(|| ReportError::NoThrust(source.clone()))?;
    let perf = a.performance();
    Ok(RunView {
        name: name.clone(),
        source: r.dir.display().to_string(),
        setup: setup(r),
        conditions: conditions(r),
        plan: plan(r),
        steps: steps_table(&a.dataset, &perf),
        figures: figures(&name, f, &perf, &e)?,
        constants: constants_table(&e),
        diagnostics: diagnostics(&e),
        warnings: e.warnings.clone(),
        exports: exports(r, opts),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_their_significant_digits() {
        assert_eq!(num(Some(1116.857), 4), "1117");
        assert_eq!(num(Some(5.392738), 4), "5.393");
        assert_eq!(num(Some(0.1213), 3), "0.121");
        assert_eq!(num(Some(6.92e-7), 5), "6.9200e-7");
        assert_eq!(num(None, 3), "–");
    }
}
