//! What `shearcell run` leaves in its output folder.

use std::process::Command;

fn shearcell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shearcell"))
}

#[test]
fn a_scene_without_series_writes_no_timeseries_and_removes_a_stale_one() {
    let dir = std::env::temp_dir().join(format!("shearcell-outputs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // Only a trajectory (a scene that lists observers has those alone): no
    // observer keeps a per-sample series.
    let text = include_str!("../../scenes/default.toml")
        .replace("warmup_strain = 20.0", "warmup_strain = 0.5")
        .replace("production_strain = 100.0", "production_strain = 1.0")
        + "\n[[observers]]\ntype = \"lammps_dump\"\nevery = 5000\n";
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    std::fs::write(out.join("timeseries.csv"), "time,p\n0,1\n").unwrap();
    let status = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(&scene)
        .status()
        .unwrap();
    assert!(status.success());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let frames = std::fs::metadata(out.join("dump.lammpstrj")).unwrap().len();
    let stale = out.join("timeseries.csv").exists();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(summary.contains("\"complete\": true"), "{summary}");
    assert!(frames > 0);
    assert!(!stale, "timeseries.csv is left from an earlier run");
}

#[test]
fn the_default_observers_write_a_timeseries_and_a_summary_whose_theory_has_the_measured_signs() {
    let dir = std::env::temp_dir().join(format!("shearcell-series-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let text = include_str!("../../scenes/default.toml")
        .replace("warmup_strain = 20.0", "warmup_strain = 0.5")
        .replace("production_strain = 100.0", "production_strain = 1.0");
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let status = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .arg(&scene)
        .status()
        .unwrap();
    let series = std::fs::read_to_string(out.join("timeseries.csv"));
    let summary = std::fs::read_to_string(out.join("summary.json"));
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(status.success());
    // The theory's p_xy* has the sign of the measured one (negative here).
    let summary: serde_json::Value = serde_json::from_str(&summary.unwrap()).unwrap();
    let measured = summary["quantities"]["p_xy_reduced"]["mean"]
        .as_f64()
        .unwrap();
    let theory = summary["theory"]["p_xy_reduced"].as_f64().unwrap();
    assert!(measured < 0.0 && theory < 0.0, "{measured} {theory}");
    let series = series.unwrap();
    let mut lines = series.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "time");
    assert!(header.contains(&"stress_xy"), "{header:?}");
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 10, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.split(',').count() == header.len()));
}
