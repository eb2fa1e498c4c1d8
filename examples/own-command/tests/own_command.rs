//! The command line of your own runs a scene with the law of your crate.

use std::process::Command;

#[test]
fn my_shearcell_runs_a_scene_with_the_linked_law() {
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
    std::fs::remove_dir_all(&dir).unwrap();
}
