//! `shearcell report`: the figures and tables of Walton & Braun (1986) from a
//! sweep's `results.csv`.
//!
//! Reads `results.csv` (and, for the equilibration check, the points'
//! `summary.json`) and writes into the output folder:
//!
//! - `fig1-<law>.svg/.png`: ln P against ln gdot for each solids fraction, with a
//!   weighted least-squares line and its slope;
//! - `fig2-n1.*`: (p_xx - p_yy)/p against nu; `fig3-R.*`: R; `fig4-pyy.*`: p_yy*;
//!   `fig5-pxy.*`: |p_xy*|; `fig6-friction.*`: |p_xy/p_yy|; the last four with the
//!   Lun et al. (1984) curves (Carnahan-Starling g0) for each constant restitution;
//! - `report.md`: the figures, the slope table, the relative deviation from Lun
//!   et al. at every shear rate for nu = 0.1-0.5, and findings set against the
//!   paper's, each computed from the data.
//!
//! State points are grouped by restitution law: `latching_spring` by `e`, and
//! `variable_e` by its speed scale `v* = omega0/S` (with `e(v0)^2 = 1/(1 + v0/v*)`),
//! so points that differ only in stiffness `K1` share a group (in the rigid limit
//! the reduced results do not depend on it); `latching_friction` by `e`, `mu`
//! and `K_t / K1` (with no kinetic-theory curve: Lun et al. (1984) is for
//! smooth spheres).

use crate::plot::{self, Figure, Series};
use crate::sweep::ResultsTable;
use anyhow::{Context, Result, ensure};
use serde_json::Value;
use shearcell_diagnostics::theory::{RadialDistribution, ShearPrediction, lun_simple_shear};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A restitution law: the group a state point belongs to.
#[derive(Clone, Debug, PartialEq)]
pub enum Law {
    /// Constant restitution `e`.
    Constant(f64),
    /// `K2 = K1 + S F_max`, with speed scale `v* = omega0 / S`, so that
    /// `e(v0)^2 = 1 / (1 + v0 / v*)`.
    Variable(f64),
    /// Friction with rotations: normal restitution `e`, Coulomb `mu`, and
    /// tangential stiffness over `K1`.
    Frictional {
        /// Normal restitution.
        e: f64,
        /// Coulomb coefficient.
        mu: f64,
        /// `K_t / K1`, rounded to four digits.
        kt: f64,
    },
    /// Any other law, by name.
    Other(String),
}

impl Law {
    /// Text for legends and tables.
    pub fn label(&self) -> String {
        match self {
            Self::Constant(e) => format!("e = {e}"),
            Self::Variable(v) => format!("variable e, v* = {v:.3}"),
            Self::Frictional { e, mu, kt } if *kt == default_kt() => format!("e = {e}, mu = {mu}"),
            Self::Frictional { e, mu, kt } => format!("e = {e}, mu = {mu}, kt/k1 = {kt}"),
            Self::Other(name) => name.clone(),
        }
    }

    /// A short name for file names.
    fn slug(&self) -> String {
        match self {
            Self::Constant(e) => format!("e{e}"),
            Self::Variable(_) => "variable-e".into(),
            Self::Frictional { e, mu, kt } => format!("e{e}-mu{mu}-kt{kt}"),
            Self::Other(name) => name.clone(),
        }
    }

    fn restitution(&self) -> Option<f64> {
        match self {
            Self::Constant(e) => Some(*e),
            _ => None,
        }
    }
}

/// One state point as the report sees it.
#[derive(Clone, Debug)]
pub struct StatePoint {
    /// The point's id (its folder under `points/`).
    pub id: String,
    /// Index into [`Study::laws`].
    pub law: usize,
    /// Solids fraction.
    pub nu: f64,
    /// Shear rate.
    pub gdot: f64,
    row: usize,
}

/// A sweep's results, grouped for the figures.
pub struct Study {
    /// The table as read.
    pub table: ResultsTable,
    /// Laws in order: constant e from high to low, then variable, then others.
    pub laws: Vec<Law>,
    /// Every row of the table.
    pub points: Vec<StatePoint>,
    /// Shear rates present, ascending.
    pub shear_rates: Vec<f64>,
    /// Solids fractions present, ascending.
    pub solids_fractions: Vec<f64>,
}

/// A fitted slope of ln P against ln gdot.
#[derive(Clone, Debug, PartialEq)]
pub struct Slope {
    /// Index into [`Study::laws`].
    pub law: usize,
    /// Solids fraction.
    pub nu: f64,
    /// Slope and its standard error.
    pub slope: f64,
    /// Standard error of the slope (from the points' errors).
    pub error: f64,
    /// Chi-squared of the fit per degree of freedom (NaN with two points).
    pub chi2_per_dof: f64,
    /// Points fitted.
    pub points: usize,
    /// Intercept of the fitted line.
    intercept: f64,
}

/// Weighted least-squares straight line through `(x, y, sigma_y)`: returns
/// `(slope, slope error, intercept, chi-squared per degree of freedom)`, or None
/// with fewer than two points or a zero or missing error.
pub fn weighted_fit(points: &[(f64, f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    if points.len() < 2 || points.iter().any(|p| !(p.2 > 0.0 && p.2.is_finite())) {
        return None;
    }
    let (mut s, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, e) in points {
        let w = 1.0 / (e * e);
        s += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let delta = s * sxx - sx * sx;
    if delta <= 0.0 {
        return None;
    }
    let slope = (s * sxy - sx * sy) / delta;
    let intercept = (sxx * sy - sx * sxy) / delta;
    let chi2: f64 = points
        .iter()
        .map(|&(x, y, e)| ((y - intercept - slope * x) / e).powi(2))
        .sum();
    let dof = points.len() - 2;
    let chi2_per_dof = if dof > 0 { chi2 / dof as f64 } else { f64::NAN };
    Some((slope, (s / delta).sqrt(), intercept, chi2_per_dof))
}

impl Study {
    /// Read `results.csv` from a sweep's output folder.
    pub fn read(dir: &Path) -> Result<Self> {
        let table = ResultsTable::read(&dir.join("results.csv"))?;
        Self::from_table(table)
    }

    /// Group a results table by law, solids fraction and shear rate.
    pub fn from_table(table: ResultsTable) -> Result<Self> {
        for column in [
            "config.law.type",
            "config.system.solids_fraction",
            "config.system.shear_rate",
        ] {
            ensure!(
                table.column(column).is_some(),
                "results.csv has no `{column}` column: was it written by `shearcell sweep`?"
            );
        }
        let num = |r: &[String], k: &str| table.number(r, k);
        let law_of = |r: &[String]| {
            let kind = table.text(r, "config.law.type").unwrap_or("");
            match kind {
                "latching_spring" => {
                    num(r, "config.law.e").map_or(Law::Other(kind.into()), Law::Constant)
                }
                "variable_e" => {
                    let mass = num(r, "config.resolved.mass").unwrap_or(1.0);
                    let k1 = num(r, "config.law.k1").unwrap_or(f64::NAN);
                    let s = num(r, "config.law.s").unwrap_or(f64::NAN);
                    // Rounded so that K1 and S scaled together stay one group.
                    Law::Variable(round_to(((k1 / (0.5 * mass)).sqrt() / s).max(0.0), 4))
                }
                "latching_friction" => match (num(r, "config.law.e"), num(r, "config.law.mu")) {
                    (Some(e), Some(mu)) => {
                        let kt = match (num(r, "config.law.kt"), num(r, "config.law.k1")) {
                            (Some(kt), Some(k1)) => round_to(kt / k1, 4),
                            _ => default_kt(),
                        };
                        Law::Frictional { e, mu, kt }
                    }
                    _ => Law::Other(kind.into()),
                },
                other => Law::Other(other.to_string()),
            }
        };
        // Constant e high to low, then variable, then friction (e high to
        // low, then mu and K_t low to high), then others.
        let rank = |l: &Law| match l {
            Law::Constant(e) => (0, -e, 0.0, 0.0),
            Law::Variable(v) => (1, *v, 0.0, 0.0),
            Law::Frictional { e, mu, kt } => (2, -e, *mu, *kt),
            Law::Other(_) => (3, 0.0, 0.0, 0.0),
        };
        let mut laws: Vec<Law> = Vec::new();
        for r in &table.rows {
            let law = law_of(r);
            if !laws.contains(&law) {
                laws.push(law);
            }
        }
        laws.sort_by(|a, b| {
            rank(a)
                .partial_cmp(&rank(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let points: Vec<StatePoint> = table
            .rows
            .iter()
            .enumerate()
            .map(|(row, r)| StatePoint {
                id: table.text(r, "id").unwrap_or("").to_string(),
                law: laws.iter().position(|l| *l == law_of(r)).unwrap_or(0),
                nu: num(r, "config.system.solids_fraction").unwrap_or(f64::NAN),
                gdot: num(r, "config.system.shear_rate").unwrap_or(f64::NAN),
                row,
            })
            .collect();
        ensure!(!points.is_empty(), "results.csv has no state points");
        let shear_rates = distinct(points.iter().map(|p| p.gdot));
        let solids_fractions = distinct(points.iter().map(|p| p.nu));
        Ok(Self {
            table,
            laws,
            points,
            shear_rates,
            solids_fractions,
        })
    }

    /// A quantity's mean and standard error at a point (`<name>_mean`, `<name>_stderr`).
    pub fn value(&self, p: &StatePoint, name: &str) -> Option<(f64, f64)> {
        let row = &self.table.rows[p.row];
        let mean = self.table.number(row, &format!("{name}_mean"))?;
        let stderr = self
            .table
            .number(row, &format!("{name}_stderr"))
            .unwrap_or(0.0);
        Some((mean, stderr))
    }

    /// Whether the error of `name` at a point levelled off (its
    /// `{name}_plateau` column; true where the table does not say): when not,
    /// the error is a lower bound.
    pub fn levelled(&self, p: &StatePoint, name: &str) -> bool {
        let row = &self.table.rows[p.row];
        self.table.text(row, &format!("{name}_plateau")) != Some("false")
    }

    /// Any numeric column at a point.
    pub fn number(&self, p: &StatePoint, column: &str) -> Option<f64> {
        self.table.number(&self.table.rows[p.row], column)
    }

    fn find(&self, law: usize, nu: f64, gdot: f64) -> Option<&StatePoint> {
        self.find_all(law, nu, gdot).next()
    }

    /// Every point at a state (more than one when a sweep repeats it, with
    /// other seeds).
    fn find_all(&self, law: usize, nu: f64, gdot: f64) -> impl Iterator<Item = &StatePoint> {
        self.points
            .iter()
            .filter(move |p| p.law == law && close(p.nu, nu) && close(p.gdot, gdot))
    }

    /// Slope of ln P against ln gdot for every (law, solids fraction) with at
    /// least two shear rates, P the pressure `(p_xx + p_yy + p_zz)/3`.
    pub fn slopes(&self) -> Vec<Slope> {
        let mut out = Vec::new();
        for law in 0..self.laws.len() {
            for &nu in &self.solids_fractions {
                let pts = self.log_pressure(law, nu);
                if let Some((slope, error, intercept, chi2_per_dof)) = weighted_fit(&pts) {
                    out.push(Slope {
                        law,
                        nu,
                        slope,
                        error,
                        chi2_per_dof,
                        points: pts.len(),
                        intercept,
                    });
                }
            }
        }
        out
    }

    /// `(ln gdot, ln P, stderr(P)/P)` at every shear rate of a law and solids fraction.
    fn log_pressure(&self, law: usize, nu: f64) -> Vec<(f64, f64, f64)> {
        self.shear_rates
            .iter()
            .filter_map(|&g| {
                let p = self.find(law, nu, g)?;
                let (m, s) = self.value(p, "pressure")?;
                (m > 0.0 && g > 0.0).then(|| (g.ln(), m.ln(), s / m))
            })
            .collect()
    }
}

/// `K_t / K1` of a friction law that gives no `kt` (as
/// `shearcell_models::friction::DEFAULT_KT_OVER_K1`), rounded as the groups.
fn default_kt() -> f64 {
    round_to(shearcell_models::friction::DEFAULT_KT_OVER_K1, 4)
}

fn round_to(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12)
}

fn distinct(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| close(*a, *b));
    v
}

/// What to plot against nu, and the theory's value of it.
struct Quantity {
    stem: &'static str,
    title: &'static str,
    y_label: &'static str,
    log_y: bool,
    /// Mean and error at a point.
    value: fn(&Study, &StatePoint) -> Option<(f64, f64)>,
    /// The Lun et al. prediction, if the theory gives one.
    theory: Option<fn(&ShearPrediction) -> f64>,
}

const AGAINST_NU: [Quantity; 5] = [
    Quantity {
        stem: "fig2-n1",
        title: "Fig. 2: first normal-stress difference",
        y_label: "(p_xx - p_yy) / p",
        log_y: false,
        value: |s, p| s.value(p, "n1_over_p"),
        theory: None,
    },
    Quantity {
        stem: "fig3-R",
        title: "Fig. 3: velocity ratio R = sigma gdot / <v^2>^1/2",
        y_label: "R",
        log_y: false,
        value: |s, p| s.value(p, "velocity_ratio"),
        theory: Some(|t| t.velocity_ratio),
    },
    Quantity {
        stem: "fig4-pyy",
        title: "Fig. 4: normal stress p_yy / (rho_p sigma^2 gdot^2)",
        y_label: "p_yy*",
        log_y: true,
        value: |s, p| s.value(p, "p_yy_reduced"),
        theory: Some(|t| t.p_yy_reduced),
    },
    Quantity {
        stem: "fig5-pxy",
        title: "Fig. 5: shear stress |p_xy| / (rho_p sigma^2 gdot^2)",
        y_label: "|p_xy*|",
        log_y: true,
        value: |s, p| s.value(p, "p_xy_reduced").map(|(m, e)| (m.abs(), e)),
        theory: Some(|t| t.p_xy_reduced),
    },
    Quantity {
        stem: "fig6-friction",
        title: "Fig. 6: dynamic friction |p_xy / p_yy|",
        y_label: "|p_xy / p_yy|",
        log_y: false,
        value: |s, p| s.value(p, "friction_ratio"),
        theory: Some(|t| t.friction_ratio),
    },
];

fn lun(e: f64, nu: f64) -> ShearPrediction {
    lun_simple_shear(e, nu, RadialDistribution::CarnahanStarling)
}

/// A figure of one quantity against nu: one point series per (shear rate,
/// law), then one theory curve per constant restitution.
fn against_nu(study: &Study, q: &Quantity) -> Figure {
    let mut series = Vec::new();
    for &g in &study.shear_rates {
        for (law, l) in study.laws.iter().enumerate() {
            let points: Vec<(f64, f64, f64)> = study
                .solids_fractions
                .iter()
                .filter_map(|&nu| {
                    let p = study.find(law, nu, g)?;
                    let (m, e) = (q.value)(study, p)?;
                    Some((nu, m, e))
                })
                .collect();
            if !points.is_empty() {
                series.push(Series {
                    label: format!("{}, gdot = {g}", l.label()),
                    points,
                    line: false,
                });
            }
        }
    }
    if let Some(theory) = q.theory {
        let (mut lo, mut hi) = (
            study.solids_fractions.first().copied().unwrap_or(0.01),
            study.solids_fractions.last().copied().unwrap_or(0.6),
        );
        if hi - lo < 1e-9 {
            // One solids fraction: the curve a tenth of it either side.
            (lo, hi) = (0.9 * lo, 1.1 * hi);
        }
        for l in &study.laws {
            let Some(e) = l.restitution() else { continue };
            let points = (0..=120)
                .map(|k| {
                    let nu = lo + (hi - lo) * k as f64 / 120.0;
                    (nu, theory(&lun(e, nu)), 0.0)
                })
                .collect();
            series.push(Series {
                label: format!("Lun et al., e = {e}"),
                points,
                line: true,
            });
        }
    }
    Figure {
        title: q.title.into(),
        x_label: "solids fraction nu".into(),
        y_label: q.y_label.into(),
        log_x: false,
        log_y: q.log_y,
        series,
    }
}

/// Figure 1 for one law: ln P against ln gdot at each nu, with the fitted lines.
fn figure_one(study: &Study, law: usize, slopes: &[Slope]) -> Figure {
    let mut points = Vec::new();
    let mut lines = Vec::new();
    for s in slopes.iter().filter(|s| s.law == law) {
        let pts = study.log_pressure(law, s.nu);
        let (x0, x1) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.0), b.max(p.0))
            });
        points.push(Series {
            label: format!("nu = {}", s.nu),
            points: pts,
            line: false,
        });
        lines.push(Series {
            label: format!("slope {:.3} ± {:.3}", s.slope, s.error),
            points: [x0, x1]
                .iter()
                .map(|&x| (x, s.intercept + s.slope * x, 0.0))
                .collect(),
            line: true,
        });
    }
    points.extend(lines);
    Figure {
        title: format!("Fig. 1: ln P against ln gdot, {}", study.laws[law].label()),
        x_label: "ln gdot".into(),
        y_label: "ln P".into(),
        log_x: false,
        log_y: false,
        series: points,
    }
}

/// Files written by [`write`](fn@write).
#[derive(Debug)]
pub struct Written {
    /// `report.md`.
    pub markdown: PathBuf,
    /// Figure stems (each has `.svg` and `.png`).
    pub figures: Vec<PathBuf>,
}

/// Read a sweep's results and write the figures and `report.md` into `out`.
pub fn write(results_dir: &Path, out: &Path) -> Result<Written> {
    let study = Study::read(results_dir)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let slopes = study.slopes();
    let mut figures = Vec::new();
    for law in 0..study.laws.len() {
        if slopes.iter().any(|s| s.law == law) {
            let stem = out.join(format!("fig1-{}", study.laws[law].slug()));
            plot::save(&figure_one(&study, law, &slopes), &stem)?;
            figures.push(stem);
        }
    }
    for q in &AGAINST_NU {
        let stem = out.join(q.stem);
        plot::save(&against_nu(&study, q), &stem)?;
        figures.push(stem);
    }
    let summaries = read_summaries(results_dir, &study);
    let unfinished = unfinished_points(results_dir, &study);
    let md = markdown(&study, &slopes, &figures, &summaries, &unfinished);
    let markdown = out.join("report.md");
    crate::output::write_atomic(&markdown, md.as_bytes())?;
    Ok(Written { markdown, figures })
}

/// Each point's summary.json, where it can be read.
fn read_summaries(dir: &Path, study: &Study) -> BTreeMap<String, Value> {
    study
        .points
        .iter()
        .filter_map(|p| {
            let path = dir.join("points").join(&p.id).join("summary.json");
            let text = std::fs::read_to_string(path).ok()?;
            Some((p.id.clone(), serde_json::from_str(&text).ok()?))
        })
        .collect()
}

/// The state points that results.csv has no row for: those the sweep
/// planned ([`crate::sweep::PLANNED_FILE`]) and any other folder under
/// `points/`, each with what its folder says of it.
fn unfinished_points(dir: &Path, study: &Study) -> Vec<(String, String)> {
    let planned = std::fs::read_to_string(dir.join(crate::sweep::PLANNED_FILE)).unwrap_or_default();
    let folders = std::fs::read_dir(dir.join("points"))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned());
    let ids: BTreeSet<String> = planned
        .lines()
        .filter(|l| !l.is_empty())
        .map(str::to_string)
        .chain(folders)
        .filter(|id| !study.points.iter().any(|p| &p.id == id))
        .collect();
    ids.into_iter()
        .map(|id| {
            let path = dir.join("points").join(&id).join("summary.json");
            let summary = std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| serde_json::from_str::<Value>(&t).ok());
            let why = match summary {
                None if path.parent().is_some_and(Path::exists) => "no summary.json".into(),
                None => "not run".into(),
                Some(s) => match s["stopped"].as_str() {
                    Some(why) => format!("stopped: {}", why.lines().next().unwrap_or(why)),
                    None => "a summary of another scene (the sweep file changed since)".into(),
                },
            };
            (id, why)
        })
        .collect()
}

/// [`pct`] of one run; of several, their mean, count and range.
fn runs_pct(d: &[f64]) -> String {
    match d {
        [] => pct(f64::NAN),
        [x] => pct(*x),
        _ => {
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            let (lo, hi) = d.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
                (a.0.min(x), a.1.max(x))
            });
            format!(
                "{} ({} runs, {} to {})",
                pct(mean),
                d.len(),
                pct(lo),
                pct(hi)
            )
        }
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:+.1} %", 100.0 * x)
    } else {
        "–".into()
    }
}

fn markdown(
    study: &Study,
    slopes: &[Slope],
    figures: &[PathBuf],
    summaries: &BTreeMap<String, Value>,
    unfinished: &[(String, String)],
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Walton & Braun (1986) parameter study\n\nFrom `results.csv`: {} state points; laws {}; \
         solids fractions {}; shear rates {}.\nTheory: Lun et al. (1984) for smooth, slightly \
         inelastic spheres, Carnahan-Starling g0, T = <c^2>/3. Errors are one standard error \
         (block averaging); † marks one that did not level off with the blocks' length, a lower \
         bound (the run is not long against the series' correlation time: run longer).\n",
        study.points.len(),
        study
            .laws
            .iter()
            .map(Law::label)
            .collect::<Vec<_>>()
            .join("; "),
        list(&study.solids_fractions),
        list(&study.shear_rates),
    );
    unfinished_section(&mut md, study, unfinished);
    setup_section(&mut md, study);
    let _ = writeln!(md, "## Figures\n");
    for f in figures {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let _ = writeln!(md, "![{name}]({name}.png)\n");
    }
    slope_section(&mut md, study, slopes);
    deviation_section(&mut md, study);
    findings_section(&mut md, study, slopes);
    evidence_section(&mut md, study, summaries);
    md
}

/// The points left out, and how many p_yy* errors are lower bounds.
fn unfinished_section(md: &mut String, study: &Study, unfinished: &[(String, String)]) {
    if !unfinished.is_empty() {
        let _ = writeln!(
            md,
            "**{} of {} state points are not in `results.csv`** (failed, interrupted or not \
             run; running the sweep again runs them):\n",
            unfinished.len(),
            unfinished.len() + study.points.len()
        );
        for (id, why) in unfinished {
            let _ = writeln!(md, "- `{id}`: {why}");
        }
        let _ = writeln!(md);
    }
    let short: Vec<&str> = study
        .points
        .iter()
        .filter(|p| !study.levelled(p, "p_yy_reduced"))
        .map(|p| p.id.as_str())
        .collect();
    if !short.is_empty() {
        let _ = writeln!(
            md,
            "The p_yy* errors of {} of {} points did not level off (lower bounds, † below): {}.\n",
            short.len(),
            study.points.len(),
            short.join(", ")
        );
    }
}

fn list(v: &[f64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn setup_section(md: &mut String, study: &Study) {
    let _ = writeln!(
        md,
        "## Setup\n\n| nu | K1 | production strain (gdot t) | warm-up strain | largest p_yy* rel. error | \
         largest overlap / sigma (gdot = {}) |\n|---|---|---|---|---|---|",
        study.shear_rates.last().copied().unwrap_or(f64::NAN)
    );
    for &nu in &study.solids_fractions {
        let at: Vec<&StatePoint> = study.points.iter().filter(|p| close(p.nu, nu)).collect();
        let collect = |f: &dyn Fn(&StatePoint) -> Option<f64>| -> Vec<f64> {
            distinct(at.iter().filter_map(|p| f(p)))
        };
        let k1 = collect(&|p| study.number(p, "config.law.k1"));
        let strain = collect(&|p| strain_of(study, p, "production"));
        let warm = collect(&|p| strain_of(study, p, "warmup"));
        let rel = at
            .iter()
            .filter_map(|p| study.value(p, "p_yy_reduced").map(|(m, e)| e / m.abs()))
            .fold(0.0, f64::max);
        let bound = if at.iter().all(|p| study.levelled(p, "p_yy_reduced")) {
            ""
        } else {
            " †"
        };
        let top = study.shear_rates.last().copied().unwrap_or(f64::NAN);
        let overlap = at
            .iter()
            .filter(|p| close(p.gdot, top))
            .filter_map(|p| study.number(p, "largest_overlap_over_diameter"))
            .fold(0.0, f64::max);
        let _ = writeln!(
            md,
            "| {nu} | {} | {} | {} | {:.2} %{bound} | {:.3} |",
            k1.iter()
                .map(|k| format!("{k:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            list(&strain),
            list(&warm),
            100.0 * rel,
            overlap
        );
    }
    let _ = writeln!(md);
}

/// A run length in strain units, from the strain or time key of the scene.
fn strain_of(study: &Study, p: &StatePoint, which: &str) -> Option<f64> {
    study
        .number(p, &format!("config.run.{which}_strain"))
        .or_else(|| {
            study
                .number(p, &format!("config.run.{which}_time"))
                .map(|t| t * p.gdot)
        })
}

fn slope_section(md: &mut String, study: &Study, slopes: &[Slope]) {
    if slopes.is_empty() {
        let _ = writeln!(
            md,
            "## Slope of ln P against ln gdot (Fig. 1)\n\nNone: a slope needs two shear rates or \
             more at one law and solids fraction (shear rates here: {}).\n",
            list(&study.shear_rates)
        );
        return;
    }
    let _ = writeln!(
        md,
        "## Slope of ln P against ln gdot (Fig. 1)\n\nWeighted least squares over the shear \
         rates, weights 1/(stderr(P)/P)^2; the error is the slope's standard error from the \
         points' errors, chi2/dof the fit's reduced chi-squared with n - 2 degrees of freedom \
         for n rates (– for two rates, through which the line passes exactly). The paper: 2.0 for nu = 0.1-0.5, lower at high nu, higher at nu = 0.025.\n\n\
         | law | nu | slope | ± | chi2/dof | rates |\n|---|---|---|---|---|---|"
    );
    for s in slopes {
        let levelled = study.shear_rates.iter().all(|&g| {
            study
                .find(s.law, s.nu, g)
                .is_none_or(|p| study.levelled(p, "pressure"))
        });
        let _ = writeln!(
            md,
            "| {} | {} | {:.4} | {:.4}{} | {} | {} |",
            study.laws[s.law].label(),
            s.nu,
            s.slope,
            s.error,
            if levelled { "" } else { " †" },
            if s.chi2_per_dof.is_nan() {
                "–".to_string()
            } else {
                format!("{:.2}", s.chi2_per_dof)
            },
            s.points
        );
    }
    let _ = writeln!(md);
}

/// Relative deviation from Lun et al. of p_yy* and |p_xy*| at a point.
fn deviations(study: &Study, p: &StatePoint, e: f64) -> Option<(f64, f64)> {
    let t = lun(e, p.nu);
    let (pyy, _) = study.value(p, "p_yy_reduced")?;
    let (pxy, _) = study.value(p, "p_xy_reduced")?;
    Some((pyy / t.p_yy_reduced - 1.0, pxy.abs() / t.p_xy_reduced - 1.0))
}

/// The solids fractions of the paper's comparison range, 0.1-0.5.
fn mid_range(study: &Study) -> Vec<f64> {
    study
        .solids_fractions
        .iter()
        .copied()
        .filter(|&nu| in_mid_range(nu))
        .collect()
}

fn deviation_section(md: &mut String, study: &Study) {
    let nus = mid_range(study);
    let _ = writeln!(
        md,
        "## Deviation from Lun et al. (1984), nu = 0.1-0.5\n\n(simulation - theory)/theory \
         at every shear rate, for p_yy* and |p_xy*|. The paper: within about 10 % (e = 0.95), \
         20 % (0.8), 40 % (0.6).\n"
    );
    let pyy: fn((f64, f64)) -> f64 = |d| d.0;
    let pxy: fn((f64, f64)) -> f64 = |d| d.1;
    for (name, pick) in [("p_yy*", pyy), ("|p_xy*|", pxy)] {
        let _ = write!(md, "| {name}: law | gdot |");
        for nu in &nus {
            let _ = write!(md, " nu = {nu} |");
        }
        let _ = writeln!(
            md,
            " largest |dev| |\n|---|---|{}---|",
            "---|".repeat(nus.len())
        );
        for (law, l) in study.laws.iter().enumerate() {
            let Some(e) = l.restitution() else { continue };
            for &g in &study.shear_rates {
                // Every run at each nu (a sweep may repeat a state).
                let devs: Vec<Vec<f64>> = nus
                    .iter()
                    .map(|&nu| {
                        study
                            .find_all(law, nu, g)
                            .filter_map(|p| deviations(study, p, e))
                            .map(pick)
                            .collect()
                    })
                    .collect();
                let worst = devs.iter().flatten().fold(0.0, |a: f64, d| a.max(d.abs()));
                let _ = write!(md, "| {} | {g} |", l.label());
                for d in &devs {
                    let _ = write!(md, " {} |", runs_pct(d));
                }
                let _ = writeln!(md, " {:.1} % |", 100.0 * worst);
            }
        }
        let _ = writeln!(md);
    }
}

/// Solids fraction where the kinetic and collisional parts of p_yy cross
/// (linear interpolation), for one law and shear rate.
fn crossing(study: &Study, law: usize, gdot: f64) -> Option<f64> {
    let diff: Vec<(f64, f64)> = study
        .solids_fractions
        .iter()
        .filter_map(|&nu| {
            let p = study.find(law, nu, gdot)?;
            let (k, _) = study.value(p, "stress_kinetic_yy")?;
            let (c, _) = study.value(p, "stress_collisional_yy")?;
            Some((nu, k - c))
        })
        .collect();
    diff.windows(2).find_map(|w| {
        let ((a, da), (b, db)) = (w[0], w[1]);
        (da > 0.0 && db <= 0.0).then(|| a + (b - a) * da / (da - db))
    })
}

/// Effective restitution of a variable-e point: the e at which the constant-e
/// points' R (same nu and shear rate), linear in e between neighbouring laws,
/// equals its R; `true` when that needs extrapolating past the laws' range.
fn effective_e(study: &Study, p: &StatePoint) -> Option<(f64, bool)> {
    let (r, _) = study.value(p, "velocity_ratio")?;
    let mut curve: Vec<(f64, f64)> = study
        .laws
        .iter()
        .enumerate()
        .filter_map(|(law, l)| {
            let e = l.restitution()?;
            let q = study.find(law, p.nu, p.gdot)?;
            Some((e, study.value(q, "velocity_ratio")?.0))
        })
        .collect();
    curve.sort_by(|a, b| a.0.total_cmp(&b.0));
    let segments: Vec<&[(f64, f64)]> = curve.windows(2).collect();
    let inside = |w: &&&[(f64, f64)]| (w[0].1 - r) * (w[1].1 - r) <= 0.0;
    // The bracketing segment, else the end segment nearer in R.
    let (w, extrapolated) = match segments.iter().find(inside) {
        Some(w) => (*w, false),
        None => {
            let (first, last) = (segments.first()?, segments.last()?);
            let nearer_first = (first[0].1 - r).abs() < (last[1].1 - r).abs();
            (if nearer_first { *first } else { *last }, true)
        }
    };
    let ((e0, r0), (e1, r1)) = (w[0], w[1]);
    (r0 != r1).then(|| (e0 + (e1 - e0) * (r - r0) / (r1 - r0), extrapolated))
}

/// Reproduced, partly or not, from how many of the cases agree.
fn verdict(hits: usize, total: usize) -> &'static str {
    match (hits, total) {
        (_, 0) => "No data",
        (h, t) if h == t => "Reproduced",
        (0, _) => "Not reproduced",
        _ => "Partly reproduced",
    }
}

fn in_mid_range(nu: f64) -> bool {
    (0.1 - 1e-9..=0.5 + 1e-9).contains(&nu)
}

/// The paper's agreement with Lun et al. over nu = 0.1-0.5, by restitution.
fn paper_bound(e: f64) -> Option<f64> {
    [(0.95, 0.10), (0.8, 0.20), (0.6, 0.40)]
        .iter()
        .find(|(pe, _)| close(*pe, e))
        .map(|&(_, b)| b)
}

fn findings_section(md: &mut String, study: &Study, slopes: &[Slope]) {
    let _ = writeln!(md, "## Findings against the paper\n");
    let constant: Vec<&Slope> = slopes
        .iter()
        .filter(|s| study.laws[s.law].restitution().is_some())
        .collect();
    let describe = |s: &Slope| {
        format!(
            "{}: {:.3} ± {:.3}",
            study.laws[s.law].label(),
            s.slope,
            s.error
        )
    };
    // 1. Slopes.
    let mid: Vec<&&Slope> = constant.iter().filter(|s| in_mid_range(s.nu)).collect();
    if !mid.is_empty() {
        let (lo, hi) = mid.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, s| {
            (a.0.min(s.slope), a.1.max(s.slope))
        });
        let within = mid.iter().filter(|s| (s.slope - 2.0).abs() <= 0.1).count();
        let low = mid
            .iter()
            .filter(|s| s.slope - 2.0 < -2.0 * s.error)
            .count();
        let _ = writeln!(
            md,
            "- **Slope 2.0 for nu = 0.1-0.5 (Fig. 1)**: {}. Constant-e slopes range {lo:.3} to \
             {hi:.3}; {within} of {} lie within 2.0 ± 0.1.{}",
            verdict(within, mid.len()),
            mid.len(),
            match low {
                0 => String::new(),
                k => format!(
                    " {k} of them lie more than 2 standard errors below 2: with K1 fixed, the \
                     spheres are softer against the faster shear (overlaps and contact times \
                     grow with gdot), which lowers every slope, not only at high nu."
                ),
            }
        );
    }
    // The paper's ends of its range: lower slopes at high nu (0.4 and up
    // here), higher at nu = 0.025 (0.05 and below); a sweep that does not
    // reach them has nothing to say about them.
    let ends = [
        (
            study
                .solids_fractions
                .last()
                .filter(|&&nu| nu >= 0.4 - 1e-9),
            "below 2 (enduring contacts)",
            -1.0,
        ),
        (
            study
                .solids_fractions
                .first()
                .filter(|&&nu| nu <= 0.05 + 1e-9),
            "above 2",
            1.0,
        ),
    ];
    for (nu, paper, sign) in ends {
        let Some(&nu) = nu else { continue };
        let at: Vec<&&Slope> = constant.iter().filter(|s| close(s.nu, nu)).collect();
        // The same law's slopes at nu = 0.1 up to below the high end's 0.4:
        // what a softness that lowers (or raises) the slopes there gives too.
        let reference = |s: &Slope| {
            let others: Vec<&&Slope> = mid
                .iter()
                .filter(|o| o.law == s.law && o.nu < 0.4 - 1e-9)
                .copied()
                .collect();
            (!others.is_empty()).then(|| {
                let k = others.len() as f64;
                let mean = others.iter().map(|o| o.slope).sum::<f64>() / k;
                let error = others.iter().map(|o| o.error.powi(2)).sum::<f64>().sqrt() / k;
                let at = list(&others.iter().map(|o| o.nu).collect::<Vec<_>>());
                (mean, error, at)
            })
        };
        // Two standard errors beyond 2 in the paper's direction, and beyond
        // the mid range's slope of the same law where there is one.
        let hits = at
            .iter()
            .filter(|s| {
                sign * (s.slope - 2.0) > 2.0 * s.error
                    && reference(s)
                        .is_none_or(|(m, e, _)| sign * (s.slope - m) > 2.0 * s.error.hypot(e))
            })
            .count();
        let compared = at.iter().any(|s| reference(s).is_some());
        if !at.is_empty() {
            let _ = writeln!(
                md,
                "- **Slope at nu = {nu} {paper}**: {} ({hits} of {} more than 2 standard errors \
                 {}{}). {}.",
                verdict(hits, at.len()),
                at.len(),
                if sign < 0.0 { "below" } else { "above" },
                if compared {
                    " 2 and, where there is one, the same law's mean slope at nu = 0.1 to 0.3"
                } else {
                    " 2"
                },
                at.iter()
                    .map(|s| match reference(s) {
                        Some((m, e, nus)) =>
                            format!("{} (at nu = {nus}: {m:.3} ± {e:.3})", describe(s)),
                        None => describe(s),
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            );
        }
    }
    // 2. Stress minimum and the kinetic/collisional crossing.
    let mut minima: BTreeMap<String, usize> = BTreeMap::new();
    let mut crossings = Vec::new();
    let (mut near, mut series, mut at_an_end) = (0, 0, 0);
    for law in 0..study.laws.len() {
        for &g in &study.shear_rates {
            let values: Vec<(f64, f64)> = study
                .solids_fractions
                .iter()
                .filter_map(|&nu| {
                    Some((nu, study.value(study.find(law, nu, g)?, "p_yy_reduced")?.0))
                })
                .collect();
            crossings.extend(crossing(study, law, g));
            // A minimum needs a point on either side (solids fractions
            // ascend): series of fewer than three say nothing of it.
            if values.len() < 3 {
                continue;
            }
            let min = (0..values.len()).min_by(|&a, &b| values[a].1.total_cmp(&values[b].1));
            match min {
                Some(k) if k > 0 && k + 1 < values.len() => {
                    let nu = values[k].0;
                    series += 1;
                    near += usize::from((0.1 - 1e-9..=0.2 + 1e-9).contains(&nu));
                    *minima.entry(nu.to_string()).or_default() += 1;
                }
                Some(_) => at_an_end += 1,
                None => {}
            }
        }
    }
    let (lo, hi) = crossings
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, &c| {
            (a.0.min(c), a.1.max(c))
        });
    let where_minima: Vec<String> = minima
        .iter()
        .map(|(nu, n)| format!("{n} at nu = {nu}"))
        .collect();
    let _ = writeln!(
        md,
        "- **Minimum of p_yy* near nu = 0.15, where the kinetic and collisional parts cross \
         (Fig. 4)**: {} ({near} of {series} (law, gdot) series with a minimum inside their \
         three or more solids fractions have it at nu = 0.1-0.2{}{}). {}.",
        verdict(near, series),
        if where_minima.is_empty() {
            String::new()
        } else {
            format!(": {}", where_minima.join(", "))
        },
        if at_an_end > 0 {
            format!(
                "; {at_an_end} more have it at an end of their solids fractions, no minimum \
                 inside the range sampled"
            )
        } else {
            String::new()
        },
        if crossings.is_empty() {
            "The kinetic and collisional parts of p_yy cross in none of the series".to_string()
        } else {
            format!(
                "The kinetic and collisional parts of p_yy cross at nu = {lo:.3}-{hi:.3} in {} \
                 series",
                crossings.len()
            )
        }
    );
    // 3. Agreement with Lun et al. within the paper's bounds.
    for (law, l) in study.laws.iter().enumerate() {
        let Some((e, bound)) = l.restitution().and_then(|e| Some((e, paper_bound(e)?))) else {
            continue;
        };
        let devs: Vec<(f64, (f64, f64))> = study
            .points
            .iter()
            .filter(|p| p.law == law && in_mid_range(p.nu))
            .filter_map(|p| Some((p.nu, deviations(study, p, e)?)))
            .collect();
        let outside_at = distinct(
            devs.iter()
                .filter(|(_, d)| d.0.abs() > bound || d.1.abs() > bound)
                .map(|(nu, _)| *nu),
        );
        let inside = devs.len()
            - devs
                .iter()
                .filter(|(_, d)| d.0.abs() > bound || d.1.abs() > bound)
                .count();
        let worst = devs
            .iter()
            .fold(0.0, |a: f64, (_, d)| a.max(d.0.abs()).max(d.1.abs()));
        let _ = writeln!(
            md,
            "- **Within {:.0} % of Lun et al. for e = {e}, nu = 0.1-0.5**: {} ({inside} of {} \
             points have both p_yy* and |p_xy*| inside; largest deviation {:.1} %{}).",
            100.0 * bound,
            verdict(inside, devs.len()),
            devs.len(),
            100.0 * worst,
            if outside_at.is_empty() {
                String::new()
            } else {
                format!("; outside at nu = {}", list(&outside_at))
            }
        );
    }
    // 4. Normal-stress differences.
    let lowest = study.shear_rates.first().copied().unwrap_or(f64::NAN);
    let dense_nu = |nu: f64| (0.3 - 1e-9..=0.5 + 1e-9).contains(&nu);
    // A low nu (below 0.3) to set against the dense ones.
    let low = study
        .solids_fractions
        .first()
        .filter(|&&nu| nu < 0.3 - 1e-9 && study.solids_fractions.iter().any(|&d| dense_nu(d)));
    if let Some(&nu0) = low {
        let n1_at = |law: usize, pick: &dyn Fn(f64) -> bool| {
            study
                .points
                .iter()
                .filter(|p| p.law == law && pick(p.nu))
                .filter_map(|p| study.value(p, "n1_over_p"))
                .map(|(m, _)| m.abs())
                .fold(0.0, f64::max)
        };
        let mut large = 0;
        let mut parts = Vec::new();
        for (law, l) in study.laws.iter().enumerate() {
            let Some((m, e)) = study
                .find(law, nu0, lowest)
                .and_then(|p| study.value(p, "n1_over_p"))
            else {
                continue;
            };
            let dense = n1_at(law, &dense_nu);
            if dense == 0.0 {
                // No point of this law at nu = 0.3-0.5 to set it against.
                continue;
            }
            large += usize::from(m > 2.0 * dense);
            parts.push(format!(
                "{}: {m:.3} ± {e:.3} (at most {dense:.3} at nu = 0.3-0.5)",
                l.label()
            ));
        }
        let _ = writeln!(
            md,
            "- **Large first normal-stress difference at low nu (Fig. 2)**: {} ({large} of {} laws \
             have (p_xx - p_yy)/p at nu = {nu0}, gdot = {lowest} more than twice its largest value \
             at nu = 0.3-0.5). {}.",
            verdict(large, parts.len()),
            parts.len(),
            parts.join("; ")
        );
    }
    let n2: Vec<(&StatePoint, f64)> = study
        .points
        .iter()
        .filter_map(|p| Some((p, study.value(p, "n2_over_p")?.0.abs())))
        .collect();
    let small = n2.iter().filter(|(_, v)| *v < 0.1).count();
    let mut over: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (p, _) in n2.iter().filter(|(_, v)| *v >= 0.1) {
        over.entry(p.law).or_default().push(p.nu);
    }
    let where_over: Vec<String> = over
        .iter()
        .map(|(&law, nus)| {
            let nus = distinct(nus.iter().copied());
            format!("{} at nu = {}", study.laws[law].label(), list(&nus))
        })
        .collect();
    let _ = writeln!(
        md,
        "- **Second difference (p_yy - p_zz)/p under 0.1 for almost all points**: {} ({small} \
         of {} points under 0.1, where 90 % or more count as almost all; largest {:.3}{}).",
        verdict(usize::from(10 * small >= 9 * n2.len()), 1),
        n2.len(),
        n2.iter().fold(0.0, |a: f64, (_, b)| a.max(*b)),
        if where_over.is_empty() {
            String::new()
        } else {
            format!("; 0.1 or more for {}", where_over.join("; "))
        }
    );
    // 5. Friction at e = 0.95.
    for (law, l) in study.laws.iter().enumerate() {
        let Some(e) = l.restitution().filter(|e| close(*e, 0.95)) else {
            continue;
        };
        let vals: Vec<(f64, f64)> = study
            .points
            .iter()
            .filter(|p| p.law == law && in_mid_range(p.nu))
            .filter_map(|p| {
                Some((
                    study.value(p, "friction_ratio")?.0,
                    lun(e, p.nu).friction_ratio,
                ))
            })
            .collect();
        if vals.is_empty() {
            continue;
        }
        let n = vals.len() as f64;
        let (sim, th) = vals
            .iter()
            .fold((0.0, 0.0), |a, v| (a.0 + v.0 / n, a.1 + v.1 / n));
        let (lo, hi) = vals
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| {
                (a.0.min(v.0), a.1.max(v.0))
            });
        let _ = writeln!(
            md,
            "- **|p_xy/p_yy| about 0.2 at e = 0.95, as Lun et al. (Fig. 6)**: {} (mean {sim:.3}, \
             range {lo:.3}-{hi:.3} over nu = 0.1-0.5 and all shear rates; Lun et al. mean {th:.3}).",
            verdict(usize::from((sim - 0.2).abs() <= 0.03), 1)
        );
    }
    // 6. Variable e.
    for (law, l) in study.laws.iter().enumerate() {
        if !matches!(l, Law::Variable(_)) || study.shear_rates.len() < 2 {
            continue;
        }
        let constant = study
            .laws
            .iter()
            .filter(|c| c.restitution().is_some())
            .count();
        if constant < 2 {
            let _ = writeln!(
                md,
                "- **{} drifts to a lower effective e at higher gdot (Fig. 3)**: No data (an \
                 effective e interpolates R between constant-e laws at the same nu and gdot: \
                 two or more are needed, the sweep has {constant}).",
                l.label()
            );
            continue;
        }
        let mut table = String::new();
        let _ = write!(table, "| nu |");
        for g in &study.shear_rates {
            let _ = write!(table, " gdot = {g} |");
        }
        let _ = writeln!(table, "\n|---|{}", "---|".repeat(study.shear_rates.len()));
        let (mut falling, mut rows) = (0, 0);
        for &nu in &study.solids_fractions {
            let effs: Vec<Option<(f64, bool)>> = study
                .shear_rates
                .iter()
                .map(|&g| study.find(law, nu, g).and_then(|p| effective_e(study, p)))
                .collect();
            let _ = write!(table, "| {nu} |");
            for e in &effs {
                let cell = match e {
                    Some((e, false)) => format!("{e:.3}"),
                    Some((e, true)) => format!("{e:.2} (extrapolated)"),
                    None => "–".into(),
                };
                let _ = write!(table, " {cell} |");
            }
            let _ = writeln!(table);
            if let (Some(Some((a, _))), Some(Some((b, _)))) = (effs.first(), effs.last()) {
                rows += 1;
                falling += usize::from(b < a);
            }
        }
        let _ = writeln!(
            md,
            "- **{} drifts to a lower effective e at higher gdot (Fig. 3)**: {} (lower at the \
             highest shear rate than at the lowest at {falling} of {rows} solids fractions). \
             Effective e: the constant e whose R, linear in e between the constant-e points \
             at the same nu and gdot, equals the point's R (extrapolated past the constant-e \
             range from its nearer end):\n\n{table}",
            l.label(),
            verdict(falling, rows)
        );
    }
    let _ = writeln!(md);
}

fn evidence_section(md: &mut String, study: &Study, summaries: &BTreeMap<String, Value>) {
    let _ = writeln!(
        md,
        "## Evidence for the differences\n\n### Stiffness: largest overlap / sigma\n\nThe same K1 at \
         every shear rate, so overlaps grow with gdot. For a constant-e law the reduced problem \
         depends on gdot only through the stiffness k* = K1 / (rho_p sigma^3 gdot^2): rigid \
         spheres give the same p* at every rate (slope 2 exactly), and a slope other than 2 \
         measures softness (for the variable law S adds a velocity scale, so there it is \
         physics). Largest overlap over all laws:\n"
    );
    let _ = write!(md, "| nu |");
    for g in &study.shear_rates {
        let _ = write!(md, " gdot = {g} |");
    }
    let _ = writeln!(md, "\n|---|{}", "---|".repeat(study.shear_rates.len()));
    for &nu in &study.solids_fractions {
        let _ = write!(md, "| {nu} |");
        for &g in &study.shear_rates {
            let v = study
                .points
                .iter()
                .filter(|p| close(p.nu, nu) && close(p.gdot, g))
                .filter_map(|p| study.number(p, "largest_overlap_over_diameter"))
                .fold(f64::NAN, f64::max);
            let _ = write!(md, " {v:.4} |");
        }
        let _ = writeln!(md);
    }
    // Reduced pressure against shear rate: rigid spheres give the same p* at every rate.
    if let (Some(&lo), Some(&hi)) = (study.shear_rates.first(), study.shear_rates.last())
        && hi > lo
    {
        let _ = write!(
            md,
            "\nRigid spheres would give the same reduced pressure p* at every shear rate (slope \
             2); the change of p* from gdot = {lo} to gdot = {hi}, by law:\n\n| law |"
        );
        for nu in &study.solids_fractions {
            let _ = write!(md, " nu = {nu} |");
        }
        let _ = writeln!(md, "\n|---|{}", "---|".repeat(study.solids_fractions.len()));
        for (law, l) in study.laws.iter().enumerate() {
            let _ = write!(md, "| {} |", l.label());
            for &nu in &study.solids_fractions {
                let p = |g| {
                    study
                        .find(law, nu, g)
                        .and_then(|p| study.value(p, "pressure_reduced"))
                        .map_or(f64::NAN, |v| v.0)
                };
                let _ = write!(md, " {} |", pct(p(hi) / p(lo) - 1.0));
            }
            let _ = writeln!(md);
        }
    }
    // g0 at high nu.
    let _ = writeln!(
        md,
        "\n### Radial distribution at high nu\n\np_yy* of Lun et al. with Carnahan-Starling and \
         Lun-Savage (nu* = 0.64) g0, against the simulation at the lowest shear rate:\n\n\
         | law | nu | CS g0 | LS g0 | p_yy* (CS) | p_yy* (LS) | simulation |\n|---|---|---|---|---|---|---|"
    );
    let lowest = study.shear_rates.first().copied().unwrap_or(f64::NAN);
    for (law, l) in study.laws.iter().enumerate() {
        let Some(e) = l.restitution() else { continue };
        for &nu in study
            .solids_fractions
            .iter()
            .filter(|&&nu| nu >= 0.4 - 1e-9)
        {
            let cs = lun(e, nu);
            let ls = lun_simple_shear(e, nu, RadialDistribution::LunSavage { nu_star: 0.64 });
            let sim = study
                .find(law, nu, lowest)
                .and_then(|p| study.value(p, "p_yy_reduced"))
                .map_or("–".into(), |(m, s)| crate::table::with_error(m, s));
            let _ = writeln!(
                md,
                "| {} | {nu} | {:.3} | {:.3} | {:.3} | {:.3} | {sim} |",
                l.label(),
                cs.g0,
                ls.g0,
                cs.p_yy_reduced,
                ls.p_yy_reduced
            );
        }
    }
    // Equilibration: the two halves of each production run.
    let mut drifting = Vec::new();
    for p in &study.points {
        let Some(rows) = summaries
            .get(&p.id)
            .and_then(|s| s["error_vs_time"].as_array())
        else {
            continue;
        };
        let at = |f: f64| {
            rows.iter()
                .find(|r| (r["fraction"].as_f64().unwrap_or(-1.0) - f).abs() < 1e-9)
                .and_then(|r| {
                    let e = &r["p_yy_reduced"];
                    Some((
                        e["mean"].as_f64()?,
                        e["stderr"].as_f64()?,
                        e["plateau"].as_bool().unwrap_or(true),
                    ))
                })
        };
        if let (Some((half, ..)), Some((full, se, plateau))) = (at(0.5), at(1.0)) {
            let second = 2.0 * full - half;
            // Each half's error is about sqrt(2) times the whole run's.
            let z = (second - half) / (2.0 * se).max(1e-300);
            if z.abs() > 3.0 {
                drifting.push(format!(
                    "{} ({:+.1} %, z = {z:.1}{})",
                    p.id,
                    100.0 * (second - half) / full,
                    if plateau {
                        ""
                    } else {
                        ", an upper bound: the error did not level off"
                    }
                ));
            }
        }
    }
    let _ = writeln!(
        md,
        "\n### Equilibration\n\np_yy* of the second half of each production run against the first \
         ({} points checked from their summary.json): {}.\n",
        summaries.len(),
        if drifting.is_empty() {
            "no point differs by more than 3 standard errors".to_string()
        } else {
            format!(
                "differing by more than 3 standard errors: {}",
                drifting.join(", ")
            )
        }
    );
    // System size at low nu.
    let lowest_nu = study.solids_fractions.first().copied().unwrap_or(f64::NAN);
    if let Some(p) = study.points.iter().find(|p| close(p.nu, lowest_nu))
        && let Some(edge) = study.number(p, "config.resolved.cell_edge")
    {
        let nu = p.nu;
        let n = study
            .number(p, "config.system.particles")
            .unwrap_or(f64::NAN);
        let g0 = RadialDistribution::CarnahanStarling.at(nu);
        let mfp = 1.0 / (6.0 * std::f64::consts::SQRT_2 * nu * g0);
        // A free path of a tenth of the cell or more: the cell is small
        // against the motion between collisions.
        let reading = if mfp >= 0.1 * edge {
            format!(
                "{:.0} % of the edge (a tenth or more), so a particle crosses a fair part of \
                 the {n}-sphere cell between collisions and the cell's size may constrain the \
                 flow there",
                100.0 * mfp / edge
            )
        } else {
            format!(
                "{:.0} % of the edge, so between collisions a particle stays well inside the \
                 {n}-sphere cell",
                100.0 * mfp / edge
            )
        };
        let _ = writeln!(
            md,
            "### System size\n\nAt nu = {nu} (the lowest solids fraction) the cell edge is \
             {edge:.2} sigma and the hard-sphere mean free path 1/(6 sqrt(2) nu g0) = {mfp:.2} \
             sigma: {reading}.\n"
        );
    }
}
