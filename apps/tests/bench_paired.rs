//! `shearcell bench --paired` times one thread against two on one state in
//! this process: both must end in the same state, bit for bit, since the
//! pair sums do not depend on the thread count.

use std::process::Command;

fn shearcell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shearcell"))
}

#[test]
fn paired_bursts_of_one_and_two_threads_end_in_the_same_state() {
    let dir = std::env::temp_dir().join(format!("shearcell-bench-paired-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("paired.json");
    // 16^3 = 4096 spheres: the fewest that a team of two splits (the
    // command refuses a team that is not one and two threads).
    let out = shearcell()
        .args([
            "bench", "--paired", "--rounds", "3", "--n", "4096", "--nu", "0.5",
        ])
        .args(["--threads", "1,2", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    let text = std::fs::read_to_string(&json);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&text.unwrap()).unwrap();
    let paired = v["paired"].as_array().unwrap();
    assert_eq!(paired.len(), 1, "one record, for two threads: {v}");
    let p = &paired[0];
    assert_eq!(p["threads"], 2);
    assert_eq!(p["rounds"], 3);
    // 4e6 particle-steps, in whole samples of 100 steps.
    assert_eq!(p["steps_per_burst"], 1000);
    assert_eq!(p["same_state"], true, "{p}");
    let rates = [&p["one_thread"], &p["many_threads"]].map(|r| r.as_f64().unwrap());
    assert!(rates.iter().all(|&r| r > 0.0 && r.is_finite()), "{p}");
    // The copies' gain, and the speed-up over it, as quartiles.
    for key in ["speedup", "copies", "of_copies"] {
        let q: Vec<f64> = p[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert!(q.len() == 3 && q[0] <= q[1] && q[1] <= q[2], "{key}: {p}");
        assert!(q.iter().all(|&x| x > 0.0 && x.is_finite()), "{key}: {p}");
    }
}

#[test]
fn paired_timing_refuses_a_scene_too_small_for_two_threads() {
    let out = shearcell()
        .args(["bench", "--paired", "--rounds", "2", "--n", "1000"])
        .args(["--nu", "0.3", "--threads", "2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("N >= 4096"), "{err}");
}
