//! `shearcell bench --paired` times one thread against two on one state in
//! this process: both must end in the same state, bit for bit, since the
//! pair sums do not depend on the thread count.

use std::process::Command;

#[test]
fn paired_bursts_of_one_and_two_threads_end_in_the_same_state() {
    let dir = std::env::temp_dir().join(format!("shearcell-bench-paired-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("paired.json");
    // 16^3 = 4096 spheres: the fewest that a team of two splits.
    let out = Command::new(env!("CARGO_BIN_EXE_shearcell"))
        .args([
            "bench", "--paired", "--rounds", "3", "--n", "4096", "--nu", "0.5",
        ])
        .args(["--threads", "1,2", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let paired = v["paired"].as_array().unwrap();
    assert_eq!(paired.len(), 1, "one record, for two threads: {v}");
    let p = &paired[0];
    assert_eq!(p["threads"], 2);
    assert_eq!(p["same_state"], true, "{p}");
    let speedup: Vec<f64> = p["speedup"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        speedup[0] > 0.0 && speedup[0] <= speedup[1] && speedup[1] <= speedup[2],
        "{p}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
