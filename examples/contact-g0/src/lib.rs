//! # shearcell-contact-g0
//!
//! An observer written outside shearcell's own `diagnostics/` crate, the way a
//! user would attach a custom diagnostic: the pair distribution function
//! `g(r)` and its value at contact `g0`, the input kinetic theory takes from
//! Carnahan-Starling.
//!
//! At each sample every pair separation is taken with the Lees-Edwards minimum
//! image (all `N (N - 1) / 2` pairs: O(N^2) per sample, so sample it sparsely
//! in large systems). Counts are normalised by the ideal-gas count, the
//! number of pairs a uniform distribution would put in the same shell:
//!
//! `g = <n_shell> / ((N/2) ((N - 1)/V) V_shell)`,
//!
//! with `(N - 1)/V` the density of the other particles seen by one, so that
//! `g(r) -> 1` at large `r` in a finite system.
//!
//! * `g0_contact` is the **shell average** over `[sigma, sigma + w)` (`w` the
//!   `shell_width`), one value per sample, with a block-averaged error; it is
//!   not extrapolated to `r = sigma`. Where `g(r)` falls steeply from contact
//!   it lies a little below the contact value (the finer the shell, the
//!   smaller the bias and the larger the noise). Pairs still overlapping
//!   (`r < sigma`, soft spheres in collision) are not in the shell.
//! * `g_of_r.csv` in the output folder: `r` (bin centre, length units) and
//!   `g` averaged over the run, in bins of `bin_width` up to `max_distance` or
//!   half the smallest cell edge, whichever is smaller.
//! * `summary.json` gets the quantity `g0_contact` and an object `contact_g0`
//!   with the shell, the Carnahan-Starling value `(2 - nu)/(2 (1 - nu)^3)` at
//!   the scene's solids fraction and the ratio of the two.
//!
//! ## In a scene
//!
//! ```toml
//! [[observers]]
//! type = "contact_g0"
//! every = 100          # steps between samples (default: run.sample_every)
//! shell_width = 0.02   # w, in diameters (default 0.02)
//! bin_width = 0.02     # g(r) bins, in diameters (default 0.02)
//! max_distance = 2.5   # g(r) range, in diameters (default 2.5)
//! ```
//!
//! It needs only positions, so it sets
//! [`needs_pairs`](Observer::needs_pairs) to false: the steps it samples do not
//! tally the virial.

use serde::{Deserialize, Serialize};
use shearcell_core::observer::{Observer, ObserverContext, ObserverSpec, Report, Sample};
use shearcell_diagnostics::record::Columns;
use shearcell_diagnostics::theory::RadialDistribution;
use std::f64::consts::PI;

/// Scene entry `[[observers]] type = "contact_g0"`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactG0Spec {
    /// Sample every this many steps (default: the run's `sample_every`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
    /// Width `w` of the contact shell `[sigma, sigma + w)`, in diameters.
    #[serde(default = "default_width")]
    pub shell_width: f64,
    /// Bin width of `g(r)`, in diameters.
    #[serde(default = "default_width")]
    pub bin_width: f64,
    /// Largest distance of `g(r)`, in diameters.
    #[serde(default = "default_max_distance")]
    pub max_distance: f64,
}

fn default_width() -> f64 {
    0.02
}

fn default_max_distance() -> f64 {
    2.5
}

/// Volume of the spherical shell `[r0, r1)`.
fn shell_volume(r0: f64, r1: f64) -> f64 {
    4.0 / 3.0 * PI * (r1.powi(3) - r0.powi(3))
}

#[typetag::serde(name = "contact_g0")]
impl ObserverSpec for ContactG0Spec {
    fn build(&self, ctx: &ObserverContext) -> Box<dyn Observer> {
        let sigma = ctx.diameter;
        let n = ctx.particles as f64;
        let invalid = [
            ("shell_width", self.shell_width),
            ("bin_width", self.bin_width),
            ("max_distance", self.max_distance),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0))
        .map(|(key, v)| format!("observers.contact_g0.{key} = {v}: must be a finite number > 0"));
        let shell = (sigma, sigma * (1.0 + self.shell_width));
        let pair_density = 0.5 * n * (n - 1.0) / ctx.volume;
        Box::new(ContactG0 {
            every: self.every.unwrap_or(ctx.sample_every),
            invalid,
            shell,
            ideal_in_shell: pair_density * shell_volume(shell.0, shell.1),
            pair_density,
            bin_width: sigma * self.bin_width,
            max_distance: sigma * self.max_distance,
            bins: Vec::new(),
            g0: Columns::new(["g0_contact"]),
            solids_fraction: n * PI / 6.0 * sigma.powi(3) / ctx.volume,
        })
    }
}

/// Accumulates pair-distance histograms.
pub struct ContactG0 {
    every: u64,
    invalid: Option<String>,
    /// The contact shell `[sigma, sigma + w)`.
    shell: (f64, f64),
    /// Pairs an ideal gas puts in the shell.
    ideal_in_shell: f64,
    /// `N (N - 1) / (2 V)`.
    pair_density: f64,
    bin_width: f64,
    max_distance: f64,
    /// Pair counts per `g(r)` bin, over all samples; sized at `begin`.
    bins: Vec<u64>,
    /// `g0` of each sample.
    g0: Columns,
    solids_fraction: f64,
}

impl ContactG0 {
    /// `g(r)` averaged over the samples: bin centres and values.
    fn g_of_r(&self) -> Columns {
        let mut out = Columns::new(["r", "g"]);
        let w = self.bin_width;
        for (k, &count) in self.bins.iter().enumerate() {
            let (r0, r1) = (k as f64 * w, (k + 1) as f64 * w);
            let ideal = self.g0.len() as f64 * self.pair_density * shell_volume(r0, r1);
            out.push(&[0.5 * (r0 + r1), count as f64 / ideal]);
        }
        out
    }
}

impl Observer for ContactG0 {
    fn name(&self) -> &str {
        "contact_g0"
    }

    fn every(&self) -> u64 {
        self.every
    }

    fn needs_pairs(&self) -> bool {
        false
    }

    fn failure(&self) -> Option<String> {
        self.invalid.clone()
    }

    fn begin(&mut self, s: &Sample<'_>) {
        // Beyond half the smallest edge the minimum image misses pairs.
        let reach = self.max_distance.min(0.5 * s.cell.length.min_element());
        self.bins = vec![0; (reach / self.bin_width).floor() as usize];
    }

    fn observe(&mut self, s: &Sample<'_>) {
        let position = &s.particles.position;
        let cut = (self.bins.len() as f64 * self.bin_width).max(self.shell.1);
        let mut in_shell = 0u64;
        for (i, ri) in position.iter().enumerate() {
            for rj in &position[i + 1..] {
                let r2 = s.cell.minimum_image(*ri - *rj).0.length_squared();
                if r2 >= cut * cut {
                    continue;
                }
                let r = r2.sqrt();
                if let Some(count) = self.bins.get_mut((r / self.bin_width) as usize) {
                    *count += 1;
                }
                in_shell += (self.shell.0..self.shell.1).contains(&r) as u64;
            }
        }
        self.g0.push(&[in_shell as f64 / self.ideal_in_shell]);
    }

    fn report(&self, r: &mut Report) {
        if self.g0.is_empty() {
            return;
        }
        let measured = self.g0.estimate("g0_contact");
        let cs = RadialDistribution::CarnahanStarling.at(self.solids_fraction);
        r.quantities.insert("g0_contact".into(), measured);
        r.extra.insert(
            "contact_g0".into(),
            serde_json::json!({
                "method": "shell average over [sigma, sigma + shell_width), not extrapolated",
                "shell": [self.shell.0, self.shell.1],
                "samples": self.g0.len(),
                "measured": measured,
                "carnahan_starling": cs,
                "measured_over_carnahan_starling": measured.mean / cs,
            }),
        );
        r.files.insert("g_of_r.csv".into(), self.g_of_r().to_csv());
        self.g0.export(r);
    }

    fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(Saved {
            bins: self.bins.clone(),
            g0: self.g0.clone(),
        })
        .ok()
    }

    fn restore(&mut self, state: serde_json::Value) -> Result<(), String> {
        let saved: Saved = serde_json::from_value(state).map_err(|e| e.to_string())?;
        self.g0.restore(saved.g0)?;
        self.bins = saved.bins;
        Ok(())
    }
}

/// What a checkpoint keeps of [`ContactG0`]: the histogram and the samples.
#[derive(Serialize, Deserialize)]
struct Saved {
    bins: Vec<u64>,
    g0: Columns,
}

#[cfg(test)]
mod tests {
    use super::*;
    use shearcell_core::DVec3;
    use shearcell_core::cell::LeesEdwardsCell;
    use shearcell_core::forces::PairTotals;
    use shearcell_core::particles::Particles;

    /// Unit spheres, sampled every step.
    fn context(particles: usize, volume: f64) -> ObserverContext {
        ObserverContext {
            particles,
            volume,
            diameter: 1.0,
            mass: 1.0,
            material_density: 6.0 / PI,
            shear_rate: 1.0,
            dt: 1e-3,
            sample_every: 1,
            spins: false,
            output_dir: None,
        }
    }

    /// An ideal gas (uniform random points) in a sheared cell has `g = 1`
    /// everywhere, contact shell included.
    #[test]
    fn an_ideal_gas_has_g_equal_to_one() {
        let (n, edge) = (1500, 12.0);
        let mut cell = LeesEdwardsCell::new(DVec3::splat(edge), 1.0);
        cell.offset = 4.7;
        let ctx = context(n, cell.volume());
        let spec = ContactG0Spec {
            every: None,
            shell_width: 0.1,
            bin_width: 0.25,
            max_distance: 5.0,
        };
        let mut obs = spec.build(&ctx);
        assert!(obs.failure().is_none());
        // splitmix64, enough for uniform points.
        let mut state = 7u64;
        let mut uniform = move || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) as f64 / u64::MAX as f64
        };
        let mut particles = Particles::uniform(n, 1.0, 1.0);
        let pairs = PairTotals::default();
        for k in 0..20 {
            for r in &mut particles.position {
                *r = DVec3::new(uniform(), uniform(), uniform()) * edge;
            }
            let sample = Sample::of_state((k, 0.0), &cell, &particles, &pairs);
            if k == 0 {
                obs.begin(&sample);
            }
            obs.observe(&sample);
        }
        let mut report = Report::default();
        obs.report(&mut report);
        let g0 = report.quantities["g0_contact"];
        assert!((g0.mean - 1.0).abs() < 0.05, "{g0:?}");
        let csv = &report.files["g_of_r.csv"];
        let rows: Vec<Vec<f64>> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(csv.lines().next(), Some("r,g"));
        assert_eq!(rows.len(), 20);
        for row in &rows[4..] {
            assert!((row[1] - 1.0).abs() < 0.05, "{row:?}");
        }
        let cs = report.extra["contact_g0"]["carnahan_starling"]
            .as_f64()
            .unwrap();
        let nu = n as f64 * PI / 6.0 / cell.volume();
        assert!((cs - (2.0 - nu) / (2.0 * (1.0 - nu).powi(3))).abs() < 1e-12);
    }

    #[test]
    fn a_bad_width_fails_before_the_run() {
        let ctx = context(10, 100.0);
        let spec: ContactG0Spec = toml::from_str("shell_width = -0.1").unwrap();
        let why = spec.build(&ctx).failure().unwrap();
        assert!(
            why.contains("observers.contact_g0.shell_width = -0.1"),
            "{why}"
        );
    }
}
