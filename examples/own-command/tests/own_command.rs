//! The command line of your own runs a scene with the observer of its crate,
//! whose name the `shearcell` binary does not know (`tests/tests/registry.rs`
//! checks that it registers no name beyond its lists): the name comes from
//! the `use coordination as _;` of `my-shearcell` alone.

use std::process::Command;

#[test]
fn my_shearcell_runs_a_scene_with_the_linked_observer() {
    let dir = std::env::temp_dir().join(format!("shearcell-own-command-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    std::fs::write(
        &scene,
        r#"
name = "own"
[system]
particles = 125
solids_fraction = 0.3
[law]
type = "spring_dashpot"
contact_time = 3.0e-3
e = 0.8
[initial]
type = "random"
[run]
warmup_strain = 0.5
production_strain = 1.0
[[observers]]
type = "stress"
[[observers]]
type = "energy"
[[observers]]
type = "coordination"
"#,
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_my-shearcell"))
        .args(["run", "--quiet", "--out"])
        .arg(dir.join("out"))
        .arg(&scene)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("out/summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["config"]["law"]["type"], "spring_dashpot");
    assert_eq!(summary["complete"], true);
    // z = 2 C / N: twice the energy observer's contacts per particle, taken
    // from the same samples.
    let q = &summary["quantities"];
    let z = q["coordination_number"]["mean"].as_f64().unwrap();
    let c = q["contacts_per_particle"]["mean"].as_f64().unwrap();
    assert!(z > 0.0 && (z - 2.0 * c).abs() <= 1e-12 * z, "{z} {c}");
    std::fs::remove_dir_all(&dir).unwrap();
}
