//! Files a run writes, each atomically (temporary file, then rename), so a
//! killed run never leaves a truncated file behind.

use anyhow::{Context, Result};
use shearcell_core::observer::Report;
use std::fmt::Write as _;
use std::path::Path;

/// Write `contents` to `path` through a temporary file in the same folder.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, contents).with_context(|| format!("writing {}", path.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming into {}", path.display()))?;
    Ok(())
}

/// The report's per-sample series as CSV: `time` first, then every other
/// column of the same length in name order.
pub fn timeseries_csv(report: &Report) -> String {
    let Some(time) = report.series.get("time") else {
        return String::new();
    };
    let columns: Vec<(&String, &Vec<f64>)> = report
        .series
        .iter()
        .filter(|(name, s)| name.as_str() != "time" && s.len() == time.len())
        .collect();
    let mut out = String::from("time");
    for (name, _) in &columns {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    for (k, t) in time.iter().enumerate() {
        let _ = write!(out, "{t}");
        for (_, s) in &columns {
            let _ = write!(out, ",{}", s[k]);
        }
        out.push('\n');
    }
    out
}
