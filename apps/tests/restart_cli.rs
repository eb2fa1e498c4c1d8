//! A run killed after a checkpoint and resumed with `--resume` writes the same
//! results, bit for bit, as the same run left alone.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn shearcell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shearcell"))
}

fn scene(dir: &Path) -> PathBuf {
    let text = include_str!("../../scenes/default.toml")
        .replace("warmup_strain = 20.0", "warmup_strain = 2.0")
        .replace("production_strain = 100.0", "production_strain = 30.0");
    let path = dir.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn physics(dir: &Path) -> (serde_json::Value, serde_json::Value, serde_json::Value) {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["complete"], true);
    (
        s["quantities"].clone(),
        s["tensors"].clone(),
        s["steps"].clone(),
    )
}

#[test]
fn a_killed_run_resumes_bit_for_bit() {
    let root = std::env::temp_dir().join(format!("shearcell-restart-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let scene = scene(&root);
    let (whole, killed) = (root.join("whole"), root.join("killed"));

    let ok = shearcell()
        .args(["run", "--quiet", "--out"])
        .arg(&whole)
        .arg(&scene)
        .status()
        .unwrap();
    assert!(ok.success());

    let mut child = shearcell()
        .args(["run", "--quiet", "--checkpoint-every", "20000", "--out"])
        .arg(&killed)
        .arg(&scene)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = killed.join("checkpoint.json");
    let deadline = Instant::now() + Duration::from_secs(120);
    while !checkpoint.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let a few more checkpoints land, then kill it mid-run.
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(checkpoint.exists(), "no checkpoint was written");
    assert!(
        !status.success(),
        "the run finished before it was killed; make it longer"
    );
    assert!(!killed.join("summary.json").exists());

    let ok = shearcell()
        .args(["run", "--quiet", "--resume"])
        .arg(&killed)
        .status()
        .unwrap();
    assert!(ok.success());
    assert_eq!(physics(&killed), physics(&whole));
    let _ = std::fs::remove_dir_all(&root);
}
