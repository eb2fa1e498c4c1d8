//! `shearcell bench --scene` prints the benchmark scene as a scene file that
//! `shearcell run` takes, with the contact time and time step of issue 6.

use std::process::Command;

fn shearcell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shearcell"))
}

/// The benchmark scene at N = 1000, nu = 0.5, as `bench --scene` prints it
/// with these further flags.
fn printed_scene(extra: &[&str]) -> String {
    let out = shearcell()
        .args(["bench", "--scene", "--n", "1000", "--nu", "0.5"])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap()
}

/// Run a printed scene for 0.02 time units with `shearcell run`; its summary.
fn run_briefly(text: &str, name: &str) -> serde_json::Value {
    let dir = std::env::temp_dir().join(format!("shearcell-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    let brief = text.replace("production_time = 1.0", "production_time = 0.02");
    std::fs::write(&scene, brief).unwrap();
    let ok = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(dir.join("run"))
        .arg(&scene)
        .status()
        .unwrap();
    assert!(ok.success());
    let summary = std::fs::read_to_string(dir.join("run/summary.json")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    serde_json::from_str(&summary).unwrap()
}

#[test]
fn the_printed_benchmark_scene_runs_with_the_benchmarks_contact_time() {
    let text = printed_scene(&[]);
    assert!(text.contains("particles = 1000") && text.contains("solids_fraction = 0.5"));
    let s = run_briefly(&text, "bench-scene");
    let resolved = &s["config"]["resolved"];
    let (t_c, dt) = (resolved["contact_time"].as_f64(), resolved["dt"].as_f64());
    // Binary contact time 0.005 and dt = t_c / 50, to the rounding of the
    // printed stiffness.
    assert!((t_c.unwrap() / 0.005 - 1.0).abs() < 1e-6, "{resolved}");
    assert!((dt.unwrap() / 1e-4 - 1.0).abs() < 1e-6, "{resolved}");
    assert_eq!(s["steps"], 200);
}

#[test]
fn the_benchmark_scene_with_mu_is_the_same_scene_with_friction() {
    let (smooth, rough) = (printed_scene(&[]), printed_scene(&["--mu", "0.5"]));
    let law = "type = \"latching_friction\"\nmu = 0.5\n";
    assert!(rough.contains(law), "{rough}");
    // Nothing else differs.
    assert_eq!(rough.replace(law, "type = \"latching_spring\"\n"), smooth);
    // It runs, with spins, at the same time step (kt = (2/7) k1: the
    // tangential half period is the normal contact's loading one, longer
    // than the contact).
    let s = run_briefly(&rough, "bench-mu");
    assert!(s["quantities"]["rotational_energy_density"]["mean"].as_f64() > Some(0.0));
    assert_eq!(s["steps"], 200);
}
