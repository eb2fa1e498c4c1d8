//! The stress (momentum-flux) tensor, kinetic and collisional parts apart.
//!
//! `P = (1/V) [ sum_i m_i c_i c_i + sum_{pairs} r_ij F_ij ]`, compressive
//! positive, `c_i` the peculiar velocity, `r_ij = r_i - r_j` (minimum image),
//! `F_ij` the force on i from j. Units: force per area (`m / (sigma t^2)` in
//! reduced units). Reduced stresses are `p_ij* = p_ij / (rho_p sigma^2 gdot^2)`.

use crate::blocking::derived;
use crate::record::{Columns, tensor_names};
use serde::{Deserialize, Serialize};
use shearcell_core::DMat3;
use shearcell_core::observer::{Estimate, Observer, ObserverContext, ObserverSpec, Report, Sample};

/// Fractions of the production run at which the error is reported.
pub const ERROR_FRACTIONS: [f64; 4] = [0.125, 0.25, 0.5, 1.0];

/// Scene entry `[[observers]] type = "stress"`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StressSpec {
    /// Sample every this many steps (default: the run's `sample_every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
}

#[typetag::serde(name = "stress")]
impl ObserverSpec for StressSpec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        let mut names = vec!["time".to_string(), "wall_seconds".to_string()];
        names.extend(tensor_names("kinetic"));
        names.extend(tensor_names("collisional"));
        names.extend(tensor_names("stress"));
        Box::new(StressObserver {
            every: self.every.unwrap_or(ctx.sample_every),
            ctx: ctx.clone(),
            columns: Columns::new(names),
        })
    }
}

/// Records the stress tensor at each sample.
pub struct StressObserver {
    every: u64,
    ctx: ObserverContext,
    columns: Columns,
}

/// What a sample gives the energy books.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyBooks {
    /// The shear stress that does the shear work, `p_yx` (row y, column x:
    /// the x momentum carried across planes of constant y, `(1/V) [sum m c_y
    /// c_x + sum y_ij F_x,ij]`). For central forces it is `p_xy`.
    pub p_yx: f64,
    /// Peculiar kinetic energy `sum (1/2) m c^2`.
    pub kinetic: f64,
    /// Rotational kinetic energy `sum (1/2) I w^2` (zero without spins).
    pub rotational: f64,
}

/// The energy books of a sample in a cell of this volume: the shear work
/// rate per volume is `-gdot p_yx`, and the energy held is `kinetic +
/// rotational` plus the pairs' stored energy.
pub fn energy_books(s: &Sample<'_>, volume: f64) -> EnergyBooks {
    let k = s.kinetic_tensor();
    // Row y, column x: column x's y element.
    EnergyBooks {
        p_yx: (k.x_axis.y + s.pairs.virial.x_axis.y) / volume,
        kinetic: 0.5 * (k.x_axis.x + k.y_axis.y + k.z_axis.z),
        rotational: s.particles.rotational_kinetic_energy(),
    }
}

fn row_major(m: DMat3) -> [f64; 9] {
    // glam is column-major: element (row a, column b) is col(b)[a].
    let mut out = [0.0; 9];
    for a in 0..3 {
        for b in 0..3 {
            out[3 * a + b] = m.col(b)[a];
        }
    }
    out
}

impl Observer for StressObserver {
    fn name(&self) -> &str {
        "stress"
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let inv_v = 1.0 / self.ctx.volume;
        let kinetic = s.kinetic_tensor() * inv_v;
        let collisional = s.pairs.virial * inv_v;
        let mut row = vec![s.time, s.wall_seconds];
        row.extend(row_major(kinetic));
        row.extend(row_major(collisional));
        row.extend(row_major(kinetic + collisional));
        self.columns.push(&row);
    }

    fn save(&self) -> Option<serde_json::Value> {
        self.columns.save()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        self.columns.restore_json(state)
    }

    fn report(&self, r: &mut Report) {
        if self.columns.is_empty() {
            return;
        }
        for part in ["kinetic", "collisional", "stress"] {
            let name = if part == "stress" {
                "stress".to_string()
            } else {
                format!("stress_{part}")
            };
            r.tensors.insert(name, self.columns.tensor(part));
        }
        let q = stress_quantities(&self.columns, self.columns.len(), &self.ctx);
        r.quantities.extend(q);
        r.extra.insert("error_vs_time".into(), self.error_vs_time());
        self.columns.export(r);
    }
}

/// Reduced stresses and stress ratios from the first `n` samples.
fn stress_quantities(c: &Columns, n: usize, ctx: &ObserverContext) -> Vec<(String, Estimate)> {
    let col = |name: &str| &c.get(name)[..n];
    let (xx, yy, zz, xy) = (
        col("stress_xx"),
        col("stress_yy"),
        col("stress_zz"),
        col("stress_xy"),
    );
    let mut out = vec![
        (
            "pressure".to_string(),
            derived(&[xx, yy, zz], |m| (m[0] + m[1] + m[2]) / 3.0),
        ),
        (
            "n1_over_p".to_string(),
            derived(&[xx, yy, zz], |m| {
                3.0 * (m[0] - m[1]) / (m[0] + m[1] + m[2])
            }),
        ),
        (
            "n2_over_p".to_string(),
            derived(&[xx, yy, zz], |m| {
                3.0 * (m[1] - m[2]) / (m[0] + m[1] + m[2])
            }),
        ),
        (
            "friction_ratio".to_string(),
            derived(&[xy, yy], |m| (m[0] / m[1]).abs()),
        ),
    ];
    let gdot = ctx.shear_rate;
    if gdot > 0.0 {
        let unit = ctx.material_density * ctx.diameter.powi(2) * gdot * gdot;
        for (name, s) in [("p_xx", xx), ("p_yy", yy), ("p_zz", zz), ("p_xy", xy)] {
            out.push((format!("{name}_reduced"), derived(&[s], |m| m[0] / unit)));
        }
        if ctx.spins {
            // Tangential forces make the tensor asymmetric; in steady shear
            // the torques balance on average, and so its antisymmetric part
            // averages to zero.
            let yx = col("stress_yx");
            out.push(("p_yx_reduced".to_string(), derived(&[yx], |m| m[0] / unit)));
            out.push((
                "antisymmetric_stress_reduced".to_string(),
                derived(&[xy, yx], |m| 0.5 * (m[0] - m[1]) / unit),
            ));
        }
        out.push((
            "pressure_reduced".to_string(),
            derived(&[xx, yy, zz], |m| (m[0] + m[1] + m[2]) / (3.0 * unit)),
        ));
    }
    out
}

impl StressObserver {
    /// p_yy* and p_xy* from the first 1/8, 1/4, 1/2 and all of the samples,
    /// with the simulated and wall time each took.
    fn error_vs_time(&self) -> serde_json::Value {
        let time = self.columns.get("time");
        let wall = self.columns.get("wall_seconds");
        let t0 = time[0] - self.every as f64 * self.ctx.dt;
        let rows: Vec<serde_json::Value> = ERROR_FRACTIONS
            .iter()
            .filter_map(|f| {
                let n = ((self.columns.len() as f64) * f).round() as usize;
                if n < 2 {
                    return None;
                }
                let q = stress_quantities(&self.columns, n, &self.ctx);
                let pick = |name: &str| q.iter().find(|(k, _)| k == name).map(|(_, e)| *e);
                let mut row = serde_json::json!({
                    "fraction": f,
                    "samples": n,
                    "simulated_time": time[n - 1] - t0,
                    "wall_seconds": wall[n - 1],
                });
                for name in ["p_yy_reduced", "p_xy_reduced", "pressure"] {
                    if let Some(e) = pick(name) {
                        row[name] = serde_json::to_value(e).unwrap_or_default();
                    }
                }
                Some(row)
            })
            .collect();
        serde_json::Value::Array(rows)
    }
}
