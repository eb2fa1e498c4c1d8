//! A thermo log, as LAMMPS prints one: every `every` steps of production one
//! line of instantaneous values, on stdout in aligned columns under a header
//! line, and as `thermo.csv` in the output folder.
//!
//! ```toml
//! [[observers]]
//! type = "thermo"
//! every = 1000      # steps between lines (required)
//! stdout = true     # print the lines during the run (default true)
//! ```
//!
//! | column (CSV) | header | value |
//! |---|---|---|
//! | `step` | `Step` | steps since the start of the run |
//! | `time` | `Time` | simulated time |
//! | `strain` | `Strain` | `gdot * time` |
//! | `temperature` | `Temp` | granular temperature `T = <c^2>/3` (mass-weighted: `sum m c^2 / (3 sum m)`) |
//! | `kinetic_energy_per_particle` | `KinEng` | `sum (1/2) m c^2 / N` (peculiar) |
//! | `potential_energy_per_particle` | `PotEng` | energy stored in the pairs `/ N` |
//! | `p_xx_reduced` ... `p_xy_reduced` | `Pxx*` ... `Pxy*` | instantaneous stresses over `rho_p sigma^2 gdot^2` (unreduced `p_xx` ... and `Pxx` ... when `gdot = 0`) |
//! | `contacts` | `Contacts` | pairs with a non-zero force |

use crate::record::Columns;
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
        let mut names: Vec<String> = [
            "step",
            "time",
            "strain",
            "temperature",
            "kinetic_energy_per_particle",
            "potential_energy_per_particle",
        ]
        .map(String::from)
        .into();
        let mut header: Vec<String> = ["Step", "Time", "Strain", "Temp", "KinEng", "PotEng"]
            .map(String::from)
            .into();
        for (a, b) in STRESS {
            let (ra, rb) = (crate::record::AXES[a], crate::record::AXES[b]);
            names.push(format!("p_{ra}{rb}{suffix}"));
            header.push(format!("P{ra}{rb}{}", if reduced { "*" } else { "" }));
        }
        names.push("contacts".into());
        header.push("Contacts".into());
        let stress_unit = if reduced {
            ctx.material_density * (ctx.diameter * ctx.shear_rate).powi(2)
        } else {
            1.0
        };
        Box::new(Thermo {
            every: self.every,
            stdout: self.stdout,
            header,
            columns: Columns::new(names),
            begun: false,
            stress_unit,
            ctx: ctx.clone(),
        })
    }

    fn prints(&self) -> bool {
        self.stdout
    }
}

/// Logs instantaneous values.
pub struct Thermo {
    every: u64,
    stdout: bool,
    header: Vec<String>,
    columns: Columns,
    /// Production has begun (the header is on stdout).
    begun: bool,
    stress_unit: f64,
    ctx: ObserverContext,
}

/// What a checkpoint keeps of a [`Thermo`] log.
#[derive(Serialize, Deserialize)]
struct SavedLog {
    begun: bool,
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

    fn failure(&self) -> Option<String> {
        (self.every == 0).then(|| "observers.thermo.every = 0: must be at least 1".to_string())
    }

    fn begin(&mut self, _s: &Sample<'_>) {
        self.begun = true;
        if self.stdout {
            println!("{}", self.header_line());
        }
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
            twice_ke / (3.0 * n * self.ctx.mass),
            0.5 * twice_ke / n,
            s.pairs.stored_energy / n,
        ];
        // glam is column-major: row a, column b is col(b)[a].
        row.extend(STRESS.map(|(a, b)| stress.col(b)[a]));
        row.push(s.pairs.active_pairs as f64);
        if self.stdout {
            println!("{}", Self::format_line(&row));
        }
        self.columns.push(&row);
    }

    fn report(&self, r: &mut Report) {
        r.files.insert("thermo.csv".into(), self.columns.to_csv());
    }

    fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(SavedLog {
            begun: self.begun,
            columns: self.columns.clone(),
        })
        .ok()
    }

    /// The lines so far; on stdout the header again if production had begun
    /// (as LAMMPS prints one at the start of each run; otherwise `begin`
    /// prints it).
    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        let saved: SavedLog = serde_json::from_value(state).map_err(|e| e.to_string())?;
        self.columns.restore(saved.columns)?;
        self.begun = saved.begun;
        if self.stdout && self.begun {
            println!("{}", self.header_line());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_line_up_under_the_header() {
        let spec = ThermoSpec {
            every: 10,
            stdout: false,
        };
        let ctx = ObserverContext {
            particles: 8,
            volume: 10.0,
            diameter: 1.0,
            mass: 1.0,
            material_density: 1.0,
            shear_rate: 1.0,
            dt: 1e-3,
            sample_every: 10,
            output_dir: None,
        };
        let obs = spec.build(&ctx);
        let mut report = Report::default();
        obs.report(&mut report);
        let csv_header = report.files["thermo.csv"]
            .lines()
            .next()
            .unwrap()
            .to_string();
        assert_eq!(
            csv_header,
            "step,time,strain,temperature,kinetic_energy_per_particle,potential_energy_per_particle,\
             p_xx_reduced,p_yy_reduced,p_zz_reduced,p_xy_reduced,contacts"
        );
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
}
