//! Named per-sample columns, shared by the observers.

use crate::blocking::estimate;
use shearcell_core::observer::{Estimate, Report, TensorEstimate};

/// Per-sample values of a fixed set of named columns.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Columns {
    names: Vec<String>,
    data: Vec<Vec<f64>>,
}

impl Columns {
    /// Columns with these names.
    pub fn new<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        let data = vec![Vec::new(); names.len()];
        Self { names, data }
    }

    /// Append one sample, one value per column in order.
    pub fn push(&mut self, row: &[f64]) {
        debug_assert_eq!(row.len(), self.data.len());
        for (c, v) in self.data.iter_mut().zip(row) {
            c.push(*v);
        }
    }

    /// The columns' names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.names.iter().map(String::as_str)
    }

    /// The series of a column.
    pub fn get(&self, name: &str) -> &[f64] {
        let k = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        &self.data[k]
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Mean and error of a column.
    pub fn estimate(&self, name: &str) -> Estimate {
        estimate(self.get(name))
    }

    /// The columns as CSV: a header line of the names, then one line per sample.
    pub fn to_csv(&self) -> String {
        let mut out = self.names.join(",");
        out.push('\n');
        for k in 0..self.len() {
            out.push_str(&self.csv_row(k));
            out.push('\n');
        }
        out
    }

    /// Sample `k` as a line of [`to_csv`](Self::to_csv), without its newline.
    pub fn csv_row(&self, k: usize) -> String {
        let row: Vec<String> = self.data.iter().map(|c| c[k].to_string()).collect();
        row.join(",")
    }

    /// The samples as JSON, for checkpoints.
    pub fn save(&self) -> Option<serde_json::Value> {
        serde_json::to_value(self).ok()
    }

    /// Replace the samples with those saved by [`save`](Self::save).
    pub fn restore_json(&mut self, state: serde_json::Value) -> Result<(), String> {
        self.restore(serde_json::from_value(state).map_err(|e| e.to_string())?)
    }

    /// Replace the samples with those of a checkpoint, if its columns match.
    pub fn restore(&mut self, saved: Columns) -> Result<(), String> {
        if saved.names != self.names {
            return Err("the checkpoint's columns do not match this observer's".into());
        }
        *self = saved;
        Ok(())
    }

    /// Copy every column into the report's time series.
    pub fn export(&self, report: &mut Report) {
        for (n, d) in self.names.iter().zip(&self.data) {
            report.series.insert(n.clone(), d.clone());
        }
    }

    /// The tensor whose components are the columns `{prefix}_{ab}`, a, b in x, y, z.
    pub fn tensor(&self, prefix: &str) -> TensorEstimate {
        let mut t = TensorEstimate::default();
        for (a, ra) in AXES.iter().enumerate() {
            for (b, rb) in AXES.iter().enumerate() {
                let s = self.get(&format!("{prefix}_{ra}{rb}"));
                let e = estimate(s);
                (t.mean[a][b], t.stderr[a][b], t.plateau[a][b]) = (e.mean, e.stderr, e.plateau);
            }
        }
        t
    }
}

/// Axis names in order.
pub const AXES: [&str; 3] = ["x", "y", "z"];

/// Names `{prefix}_xx`, `{prefix}_xy`, ... in row-major order.
pub fn tensor_names(prefix: &str) -> Vec<String> {
    AXES.iter()
        .flat_map(|a| AXES.iter().map(move |b| format!("{prefix}_{a}{b}")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tensor_component_that_drifts_over_the_run_has_no_plateau() {
        // Independent uniform draws (splitmix64), then one slow component.
        let uniform = |i: u64| {
            let mut z = i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut c = Columns::new(tensor_names("s"));
        for t in 0..4000u64 {
            let mut row: Vec<f64> = (0..9).map(|k| uniform(t * 9 + k + 1)).collect();
            // s_xy: a slow swing, correlated over the whole run.
            row[1] = (t as f64 * std::f64::consts::PI / 4000.0).sin();
            c.push(&row);
        }
        let t = c.tensor("s");
        for (k, name) in tensor_names("s").iter().enumerate() {
            let (a, b) = (k / 3, k % 3);
            assert_eq!(t.plateau[a][b], k != 1, "{name}");
            assert_eq!(
                t.stderr[a][b],
                crate::blocking::blocked(c.get(name)).stderr,
                "{name}"
            );
        }
    }
}
