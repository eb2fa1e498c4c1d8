//! A thermo log, as LAMMPS prints one: every `every` steps one line of
//! instantaneous values, on stdout in aligned columns under a header line
//! (again at the start of production, as LAMMPS prints one for each `run`),
//! and streamed into `thermo.csv` in the output folder, each line flushed as
//! it is taken (`tail -f` follows a run; a killed run keeps its lines). The
//! warm-up is logged too (its lines are those with `step` up to the run's
//! `warmup_steps`, in `summary.json`), to show the approach to the steady
//! state; `warmup = false` logs production alone.
//!
//! ```toml
//! [[observers]]
//! type = "thermo"
//! every = 1000      # steps between lines (required)
//! stdout = true     # print the lines during the run (default true)
//! warmup = true     # log the warm-up too (default true)
//! ```
//!
//! | column (CSV) | header | value |
//! |---|---|---|
//! | `step` | `Step` | steps since the start of the run |
//! | `time` | `Time` | simulated time |
//! | `strain` | `Strain` | `gdot * time` |
//! | `temperature_reduced` | `Temp*` | granular temperature `T = <c^2>/3` (mass-weighted: `sum m c^2 / (3 sum m)`) over `(sigma gdot)^2`, the summary's `T*` (unreduced `temperature` and `Temp` when `gdot = 0`) |
//! | `kinetic_energy_per_particle` | `KinEng` | `sum (1/2) m c^2 / N` (peculiar) |
//! | `potential_energy_per_particle` | `PotEng` | energy stored in the pairs `/ N` |
//! | `rotational_energy_per_particle` | `RotEng` | `sum (1/2) I w^2 / N`, only with a law that spins the spheres |
//! | `p_xx_reduced` ... `p_xy_reduced` | `Pxx*` ... `Pxy*` | instantaneous stresses over `rho_p sigma^2 gdot^2` (unreduced `p_xx` ... and `Pxx` ... when `gdot = 0`) |
//! | `contacts` | `Contacts` | pairs with a non-zero force |
//!
//! A sampled step completes its last half kick on its own instead of
//! merging it into the next step's first (as for every observer's samples),
//! so adding the log, or its warm-up lines, changes a run's last bits: its
//! results move within their error bars, not beyond.
//!
//! Resumed from a checkpoint, the log holds the lines up to it and, when the
//! run goes on, writes `thermo.csv` anew from them (into whichever folder the
//! run resumes into; a refused resume leaves the file as it was).

use crate::record::Columns;
use crate::stream::Stream;
use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Scene entry `[[observers]] type = "thermo"`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThermoSpec {
    /// Steps between lines (at least 1).
    pub every: u64,
    /// Print each line on stdout as it is taken.
    #[serde(default = "yes")]
    pub stdout: bool,
    /// Log the warm-up too.
    #[serde(default = "yes")]
    pub warmup: bool,
}

fn yes() -> bool {
    true
}

/// Stress components in the log, row then column.
const STRESS: [(usize, usize); 4] = [(0, 0), (1, 1), (2, 2), (0, 1)];
/// Header width of each column on stdout.
const WIDTH: usize = 13;

#[typetag::serde(name = "thermo")]
impl ObserverSpec for ThermoSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        let reduced = ctx.shear_rate > 0.0;
        let suffix = if reduced { "_reduced" } else { "" };
        let star = if reduced { "*" } else { "" };
        let mut names: Vec<String> = [
            "step",
            "time",
            "strain",
            &format!("temperature{suffix}"),
            "kinetic_energy_per_particle",
            "potential_energy_per_particle",
        ]
        .map(String::from)
        .into();
        let mut header: Vec<String> = [
            "Step",
            "Time",
            "Strain",
            &format!("Temp{star}"),
            "KinEng",
            "PotEng",
        ]
        .map(String::from)
        .into();
        if ctx.spins {
            names.push("rotational_energy_per_particle".into());
            header.push("RotEng".into());
        }
        for (a, b) in STRESS {
            let (ra, rb) = (crate::record::AXES[a], crate::record::AXES[b]);
            names.push(format!("p_{ra}{rb}{suffix}"));
            header.push(format!("P{ra}{rb}{star}"));
        }
        names.push("contacts".into());
        header.push("Contacts".into());
        // Reduced as the summary's T* and p_ij*.
        let (temperature_unit, stress_unit) = if reduced {
            let t = (ctx.diameter * ctx.shear_rate).powi(2);
            (t, ctx.material_density * t)
        } else {
            (1.0, 1.0)
        };
        Box::new(Thermo {
            every: self.every,
            stdout: self.stdout,
            warmup: self.warmup,
            header,
            file: ctx
                .output_dir
                .as_deref()
                .filter(|_| self.every > 0)
                .map(|dir| Stream::open("thermo", FILE, Some(dir))),
            columns: Columns::new(names),
            header_due: true,
            temperature_unit,
            stress_unit,
            ctx: ctx.clone(),
        })
    }

    fn prints(&self) -> bool {
        self.stdout
    }
}

/// The log's file in the output folder.
const FILE: &str = "thermo.csv";

/// Logs instantaneous values.
pub struct Thermo {
    every: u64,
    stdout: bool,
    warmup: bool,
    header: Vec<String>,
    /// `thermo.csv`, when the run has an output folder.
    file: Option<Stream>,
    columns: Columns,
    /// The header goes on stdout before the next line.
    header_due: bool,
    temperature_unit: f64,
    stress_unit: f64,
    ctx: ObserverContext,
}

/// What a checkpoint keeps of a [`Thermo`] log.
#[derive(Serialize, Deserialize)]
struct SavedLog {
    columns: Columns,
}

impl Thermo {
    /// The header line of the stdout log.
    fn header_line(&self) -> String {
        self.header.iter().map(|h| format!("{h:>WIDTH$}")).collect()
    }

    /// A row as it is printed: step and contacts as integers, the rest to six
    /// significant digits.
    fn format_line(row: &[f64]) -> String {
        let last = row.len() - 1;
        row.iter()
            .enumerate()
            .map(|(k, &x)| {
                if k == 0 || k == last {
                    format!("{:>WIDTH$}", x as u64)
                } else if x != 0.0 && !(1e-3..1e6).contains(&x.abs()) {
                    format!("{x:>WIDTH$.5e}")
                } else {
                    format!("{x:>WIDTH$.6}")
                }
            })
            .collect()
    }
}

impl Observer for Thermo {
    fn name(&self) -> &str {
        "thermo"
    }

    fn every(&self) -> u64 {
        self.every.max(1)
    }

    fn samples_warmup(&self) -> bool {
        self.warmup
    }

    fn failure(&self) -> Option<String> {
        if self.every == 0 {
            return Some("observers.thermo.every = 0: must be at least 1".to_string());
        }
        self.file.as_ref().and_then(Stream::failure)
    }

    /// `thermo.csv` written anew: its header, and the lines so far (none in
    /// a fresh run; those up to the checkpoint in a resumed one).
    fn start(&mut self) {
        if let Some(file) = &mut self.file {
            file.rewrite(self.columns.to_csv().as_bytes());
        }
    }

    fn begin(&mut self, _s: &Sample<'_>) {
        self.header_due = true;
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let n = self.ctx.particles as f64;
        let kinetic = s.kinetic_tensor();
        let twice_ke = kinetic.x_axis.x + kinetic.y_axis.y + kinetic.z_axis.z;
        let stress = (kinetic + s.pairs.virial) * (1.0 / (self.ctx.volume * self.stress_unit));
        let mut row = vec![
            s.step as f64,
            s.time,
            self.ctx.shear_rate * s.time,
            twice_ke / (3.0 * n * self.ctx.mass * self.temperature_unit),
            0.5 * twice_ke / n,
            s.pairs.stored_energy / n,
        ];
        if self.ctx.spins {
            row.push(s.particles.rotational_kinetic_energy() / n);
        }
        // glam is column-major: row a, column b is col(b)[a].
        row.extend(STRESS.map(|(a, b)| stress.col(b)[a]));
        row.push(s.pairs.active_pairs as f64);
        if self.stdout {
            if std::mem::take(&mut self.header_due) {
                println!("{}", self.header_line());
            }
            println!("{}", Self::format_line(&row));
        }
        self.columns.push(&row);
        if let Some(file) = &mut self.file {
            let line = self.columns.csv_row(self.columns.len() - 1);
            file.append(|out| writeln!(out, "{line}"));
        }
    }

    fn report(&self, r: &mut Report) {
        if let Some(file) = &self.file {
            r.extra.insert(
                "thermo".into(),
                serde_json::json!({
                    "file": file.path().display().to_string(),
                    "lines": self.columns.len(),
                    "every": self.every,
                    "warmup": self.warmup,
                }),
            );
        }
    }

    fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(SavedLog {
            columns: self.columns.clone(),
        })
        .ok()
    }

    fn abandon(&mut self) {
        if let Some(file) = &mut self.file {
            file.abandon();
        }
    }

    /// The lines so far (`thermo.csv` is written anew from them when the
    /// run goes on, [`start`](Observer::start)); on stdout the header again
    /// before the next line.
    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        let saved: SavedLog = serde_json::from_value(state).map_err(|e| e.to_string())?;
        self.columns.restore(saved.columns)?;
        self.header_due = true;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shearcell_core::DVec3;
    use shearcell_core::cell::LeesEdwardsCell;
    use shearcell_core::forces::PairTotals;
    use shearcell_core::particles::Particles;

    fn context(output_dir: Option<std::path::PathBuf>) -> ObserverContext {
        ObserverContext {
            particles: 8,
            volume: 10.0,
            diameter: 1.0,
            mass: 1.0,
            material_density: 1.0,
            shear_rate: 1.0,
            dt: 1e-3,
            sample_every: 10,
            spins: false,
            output_dir,
        }
    }

    fn spec() -> ThermoSpec {
        ThermoSpec {
            every: 10,
            stdout: false,
            warmup: true,
        }
    }

    #[test]
    fn lines_line_up_under_the_header() {
        let row = [
            120.0, 0.12, 0.12, 1.5e-4, 2.25e-4, 3.0e-7, 0.61, 0.58, 0.55, -0.21, 17.0,
        ];
        let line = Thermo::format_line(&row);
        assert_eq!(line.len(), WIDTH * row.len());
        assert!(line.starts_with(&format!("{:>WIDTH$}", 120)));
        assert!(line.ends_with(&format!("{:>WIDTH$}", 17)));
        assert!(line.contains("1.50000e-4"), "{line}");
        assert!(line.contains("-0.210000"), "{line}");
    }

    #[test]
    fn each_line_is_in_the_file_as_it_is_taken_and_a_resume_writes_the_file_anew() {
        let base = std::env::temp_dir().join(format!("shearcell-thermo-{}", std::process::id()));
        let (here, there) = (base.join("here"), base.join("there"));
        std::fs::create_dir_all(&here).unwrap();
        let read = |dir: &std::path::Path| std::fs::read_to_string(dir.join(FILE)).unwrap();
        std::fs::write(here.join(FILE), "an earlier run's log\n").unwrap();
        let mut log = spec().build(&context(Some(here.clone())));
        assert_eq!(log.failure(), None);
        assert!(log.samples_warmup());
        assert_eq!(
            read(&here),
            "an earlier run's log\n",
            "kept until the run starts"
        );
        log.start();
        let header = "step,time,strain,temperature_reduced,kinetic_energy_per_particle,\
                      potential_energy_per_particle,p_xx_reduced,p_yy_reduced,p_zz_reduced,\
                      p_xy_reduced,contacts\n";
        assert_eq!(read(&here), header);
        // Eight spheres of mass 1 at rest but for sphere 0: c = (0, 2, 0) at
        // y = 1 (the flow there is (1, 0, 0)). K = 4 in yy: T = 4 / 24,
        // p_yy = 4 / V = 0.4 (rho_p sigma^2 gdot^2 = 1).
        let cell = LeesEdwardsCell::new(DVec3::new(2.0, 2.0, 2.5), 1.0);
        let mut p = Particles::uniform(8, 1.0, 1.0);
        p.position.iter_mut().for_each(|r| r.y = 1.0);
        p.velocity.iter_mut().for_each(|v| v.x = 1.0);
        p.velocity[0].y = 2.0;
        let pairs = PairTotals::default();
        let sample = |step| Sample::of_state((step, step as f64 * 1e-3), &cell, &p, &pairs);
        log.observe(&sample(10));
        let one = read(&here);
        let line = one.strip_prefix(header).expect("the header first");
        let numbers: Vec<f64> = line.trim().split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(numbers[..3], [10.0, 0.01, 0.01]);
        assert!((numbers[3] - 4.0 / 24.0).abs() < 1e-15, "{line}");
        assert!((numbers[7] - 0.4).abs() < 1e-15, "{line}");
        log.observe(&sample(20));
        let two = read(&here);
        assert!(two.starts_with(&one) && two.lines().count() == 3, "{two}");
        let saved = log.save().unwrap();
        log.observe(&sample(30));
        // Resumed elsewhere from the checkpoint after two lines.
        let mut resumed = spec().build(&context(Some(there.clone())));
        resumed.restore(saved).unwrap();
        assert_eq!(read(&there), "", "not written before the run goes on");
        resumed.start();
        assert_eq!(read(&there), two);
        resumed.observe(&sample(30));
        assert_eq!(read(&there), read(&here));
        let mut report = Report::default();
        resumed.report(&mut report);
        assert_eq!(report.extra["thermo"]["lines"], 3);
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn temperature_and_stresses_are_reduced_as_in_the_summary() {
        // One sphere of eight moving at c = (0, 2, 0) against the flow; at
        // gdot = 2, sigma = 1: T = 4/24 over (sigma gdot)^2 = 4, p_yy = 4/V
        // over rho_p (sigma gdot)^2 = 4.
        // With spins, one sphere turning at 4 about z: I w^2 / 2 = 0.1 * 16 /
        // 2 over 8 spheres, in the column after the potential energy.
        let ctx = ObserverContext {
            shear_rate: 2.0,
            spins: true,
            ..context(None)
        };
        let mut log = spec().build(&ctx);
        let cell = LeesEdwardsCell::new(DVec3::splat(2.0), 2.0);
        let mut p = Particles::uniform(8, 1.0, 1.0);
        p.velocity[0] = DVec3::new(0.0, 2.0, 0.0);
        p.keep_spins(true);
        p.spin[3] = DVec3::new(0.0, 0.0, 4.0);
        let pairs = PairTotals::default();
        log.observe(&Sample::of_state((10, 0.01), &cell, &p, &pairs));
        let saved = log.save().unwrap();
        let names = saved["columns"]["names"].as_array().unwrap();
        let value = |name: &str| {
            let k = names.iter().position(|n| n == name).unwrap();
            saved["columns"]["data"][k][0].as_f64().unwrap()
        };
        assert!((value("temperature_reduced") - 4.0 / 24.0 / 4.0).abs() < 1e-15);
        assert!((value("p_yy_reduced") - 0.4 / 4.0).abs() < 1e-15);
        assert!((value("kinetic_energy_per_particle") - 0.25).abs() < 1e-15);
        assert!((value("rotational_energy_per_particle") - 0.1).abs() < 1e-15);
        assert_eq!(names[6], "rotational_energy_per_particle");
    }

    #[test]
    fn without_an_output_folder_the_log_writes_no_file_and_does_not_fail() {
        let log = spec().build(&context(None));
        assert_eq!(log.failure(), None);
        let mut report = Report::default();
        log.report(&mut report);
        assert!(report.files.is_empty() && report.extra.is_empty());
    }
}
