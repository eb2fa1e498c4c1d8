//! `shearcell bench --scene` prints the benchmark scene as a scene file that
//! `shearcell run` takes, with the contact time and time step of issue 6.

use std::process::Command;

fn shearcell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shearcell"))
}

#[test]
fn the_printed_benchmark_scene_runs_with_the_benchmarks_contact_time() {
    let out = shearcell()
        .args(["bench", "--scene", "--n", "1000", "--nu", "0.5"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("particles = 1000") && text.contains("solids_fraction = 0.5"));

    let dir = std::env::temp_dir().join(format!("shearcell-bench-scene-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        text.replace("production_time = 1.0", "production_time = 0.02"),
    )
    .unwrap();
    let ok = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(dir.join("run"))
        .arg(&scene)
        .status()
        .unwrap();
    assert!(ok.success());

    let summary = std::fs::read_to_string(dir.join("run/summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&summary).unwrap();
    let resolved = &s["config"]["resolved"];
    let (t_c, dt) = (resolved["contact_time"].as_f64(), resolved["dt"].as_f64());
    // Binary contact time 0.005 and dt = t_c / 50, to the rounding of the
    // printed stiffness.
    assert!((t_c.unwrap() / 0.005 - 1.0).abs() < 1e-6, "{resolved}");
    assert!((dt.unwrap() / 1e-4 - 1.0).abs() < 1e-6, "{resolved}");
    assert_eq!(s["steps"], 200);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_benchmark_scene_with_mu_is_the_same_scene_with_friction() {
    let scene = |extra: &[&str]| {
        let out = shearcell()
            .args(["bench", "--scene", "--n", "1000", "--nu", "0.5"])
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    let (smooth, rough) = (scene(&[]), scene(&["--mu", "0.5"]));
    assert!(
        rough.contains("type = \"latching_friction\"\nmu = 0.5\n"),
        "{rough}"
    );
    // Nothing else differs.
    let rest = rough.replace(
        "type = \"latching_friction\"\nmu = 0.5\n",
        "type = \"latching_spring\"\n",
    );
    assert_eq!(rest, smooth);
    // It runs, with spins.
    let dir = std::env::temp_dir().join(format!("shearcell-bench-mu-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scene.toml");
    std::fs::write(
        &file,
        rough.replace("production_time = 1.0", "production_time = 0.02"),
    )
    .unwrap();
    let run = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(dir.join("run"))
        .arg(&file)
        .status()
        .unwrap();
    assert!(run.success());
    let summary = std::fs::read_to_string(dir.join("run/summary.json")).unwrap();
    assert!(summary.contains("rotational_energy_density"));
    std::fs::remove_dir_all(&dir).unwrap();
}
