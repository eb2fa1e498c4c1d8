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
