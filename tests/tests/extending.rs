//! Extending and looking (issue 7): `scenes/extended.toml` (an outside law,
//! an outside observer, trajectories and a thermo log) runs and writes what it
//! promises; the trajectories' tilt is the Lees-Edwards offset; the thermo
//! log's columns; and the guide's code is quoted verbatim from the sources.

use serde_json::Value;
use shearcell_app::runner::{execute_in, load_scene};
use shearcell_core::config::Scene;
use shearcell_core::prepare::{prepare, prepare_in};
use shearcell_core::run::Progress;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is in the repository")
        .to_path_buf()
}

/// A fresh, empty folder of the system's temporary folder.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("shearcell-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `scenes/extended.toml`, shortened, with frames and log lines every 2000
/// steps (the LAMMPS dump's in the warm-up too).
fn short_extended() -> Scene {
    let mut t: toml::Table = toml::from_str(&read(&repo().join("scenes/extended.toml"))).unwrap();
    let run = t["run"].as_table_mut().unwrap();
    run.insert("warmup_strain".into(), 1.0.into());
    run.insert("production_strain".into(), 4.0.into());
    for o in t["observers"].as_array_mut().unwrap() {
        let o = o.as_table_mut().unwrap();
        if o.contains_key("every") {
            o.insert("every".into(), 2000.into());
        }
        let set = match o["type"].as_str() {
            Some("thermo") => Some(("stdout", false)),
            Some("lammps_dump") => Some(("warmup", true)),
            _ => None,
        };
        if let Some((key, value)) = set {
            o.insert(key.into(), value.into());
        }
    }
    Scene::from_toml(&toml::to_string(&t).unwrap()).unwrap()
}

fn numbers(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .map(|x| x.parse().unwrap_or_else(|_| panic!("{x:?} in {line:?}")))
        .collect()
}

/// The offset folded into [-L/2, L/2).
fn fold(offset: f64, l: f64) -> f64 {
    offset - l * (offset / l + 0.5).floor()
}

/// Steps and xy tilts of the frames of a LAMMPS text dump; checks each frame's
/// layout and that every atom lies inside the tilted cell.
fn lammps_frames(text: &str, n: usize, l: f64) -> Vec<(u64, f64)> {
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len() % (9 + n), 0);
    lines
        .chunks(9 + n)
        .map(|f| {
            assert_eq!(f[0], "ITEM: TIMESTEP");
            assert_eq!(f[2..4], ["ITEM: NUMBER OF ATOMS", &n.to_string()]);
            assert_eq!(f[4], "ITEM: BOX BOUNDS xy xz yz pp pp pp");
            let (x, y, z) = (numbers(f[5]), numbers(f[6]), numbers(f[7]));
            let xy = x[2];
            assert!((x[0] - xy.min(0.0)).abs() < 1e-12 && (x[1] - l - xy.max(0.0)).abs() < 1e-12);
            assert_eq!((y, z), (vec![0.0, l, 0.0], vec![0.0, l, 0.0]));
            assert_eq!(f[8], "ITEM: ATOMS id type x y z vx vy vz radius fx fy fz");
            for (k, atom) in f[9..].iter().enumerate() {
                let a = numbers(atom);
                assert_eq!(a[..2], [(k + 1) as f64, 1.0]);
                let along_a = (a[2] - xy * a[3] / l) / l;
                assert!((0.0..1.0).contains(&along_a), "{atom}");
            }
            (f[1].parse().unwrap(), xy)
        })
        .collect()
}

#[test]
fn extended_scene_runs_and_writes_its_files() {
    let dir = scratch("extended");
    let out = execute_in(short_extended(), Some(&dir), &mut |_: Progress| {}).unwrap();
    out.write(&dir).unwrap();
    let summary: Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    let resolved = &summary["config"]["resolved"];
    let (dt, l) = (
        resolved["dt"].as_f64().unwrap(),
        resolved["cell_edge"].as_f64().unwrap(),
    );
    let n = 125;

    // The outside law ran, with the time step from its contact time.
    assert_eq!(summary["config"]["law"]["type"], "spring_dashpot");
    assert!((dt - 3e-3 / 50.0).abs() < 1e-15);
    assert_eq!(summary["history_bytes"], 0);

    // The outside observer: g0 in summary.json, compared with Carnahan-Starling, and g(r).
    let g0 = summary["quantities"]["g0_contact"]["mean"]
        .as_f64()
        .unwrap();
    let cs = summary["contact_g0"]["carnahan_starling"].as_f64().unwrap();
    assert!((cs - 2.4781).abs() < 1e-4, "{cs}");
    assert!((1.5..4.0).contains(&g0), "{g0}");
    let g_of_r = read(&dir.join("g_of_r.csv"));
    assert_eq!(g_of_r.lines().next(), Some("r,g"));
    let g: Vec<f64> = g_of_r
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(g.len(), 125); // 2.5 diameters in bins of 0.02
    assert!(
        g[..45].iter().all(|&g| g == 0.0),
        "no pairs closer than 0.9 sigma"
    );

    // Thermo: the columns, strain = gdot * time, time = step * dt, a line every 2000 steps.
    let thermo = read(&dir.join("thermo.csv"));
    let mut lines = thermo.lines();
    assert_eq!(
        lines.next(),
        Some(
            "step,time,strain,temperature_reduced,kinetic_energy_per_particle,potential_energy_per_particle,\
             p_xx_reduced,p_yy_reduced,p_zz_reduced,p_xy_reduced,contacts"
        )
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let production = resolved["production_steps"].as_u64().unwrap();
    let warmup = resolved["warmup_steps"].as_u64().unwrap();
    // The warm-up's lines, then production's.
    let warm = rows.iter().take_while(|r| r[0] <= warmup as f64).count();
    assert_eq!(warm as u64, warmup / 2000);
    assert_eq!((rows.len() - warm) as u64, production / 2000);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 11);
        let step = match k.checked_sub(warm) {
            None => 2000 * (k as u64 + 1),
            Some(j) => warmup + 2000 * (j as u64 + 1),
        };
        assert_eq!(r[0], step as f64);
        assert!((r[1] - r[0] * dt).abs() < 1e-9 * r[1], "{r:?}");
        assert_eq!(r[2], 1.0 * r[1], "strain = shear_rate * time");
        assert!(
            r[3] > 0.0 && (r[4] - 1.5 * r[3]).abs() < 1e-9 * r[4],
            "{r:?}"
        );
        assert!(r[10] >= 0.0 && r[10].fract() == 0.0);
    }

    // Trajectories: a frame at the start of production and one per log line
    // after it; the LAMMPS dump (warmup = true here) also one per warm-up
    // line, the start of production not twice. The tilt is the Lees-Edwards
    // offset gdot Ly t mod Lx, folded.
    let steps = |rows: &[Vec<f64>]| rows.iter().map(|r| r[0] as u64).collect::<Vec<_>>();
    let production_frames = [vec![warmup], steps(&rows[warm..])].concat();
    let mut all_frames = steps(&rows[..warm]);
    if all_frames.last() != Some(&warmup) {
        all_frames.push(warmup);
    }
    all_frames.extend(&production_frames[1..]);
    let tilt = |step: u64| fold((l * step as f64 * dt) % l, l);
    let frames = lammps_frames(&read(&dir.join("dump.lammpstrj")), n, l);
    assert_eq!(frames.iter().map(|f| f.0).collect::<Vec<_>>(), all_frames);
    for &(step, xy) in &frames {
        assert!((xy - tilt(step)).abs() < 1e-6, "step {step}: {xy}");
        assert!((-0.5 * l..0.5 * l).contains(&xy));
    }
    let xyz = read(&dir.join("trajectory.extxyz"));
    let headers: Vec<&str> = xyz.lines().skip(1).step_by(n + 2).collect();
    assert_eq!(headers.len(), production_frames.len());
    for (h, &step) in headers.iter().zip(&production_frames) {
        let lattice = h.split('"').nth(1).unwrap();
        let v = numbers(lattice);
        assert_eq!(v[..3], [l, 0.0, 0.0], "{h}");
        assert!((v[3] - tilt(step)).abs() < 1e-6, "{h}");
        assert_eq!(v[4..], [l, 0.0, 0.0, 0.0, l], "{h}");
        assert!(h.contains(&format!(" Step={step} ")) && h.ends_with("pbc=\"T T T\""));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn extended_scene_as_shipped_needs_an_output_folder() {
    let scene = || load_scene(Some(&repo().join("scenes/extended.toml"))).unwrap();
    let why = prepare(scene()).err().unwrap().to_string();
    assert!(why.contains("no output folder"), "{why}");
    let dir = scratch("extended-prepare");
    let p = prepare_in(scene(), Some(&dir)).unwrap();
    assert_eq!(p.sim.law_name(), "spring_dashpot");
    assert!(dir.join("dump.lammpstrj").exists() && dir.join("trajectory.extxyz").exists());
    drop(p);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every code block of `docs/extending.md` says where it is quoted from
/// (`<!-- quoted from PATH -->`, or `<!-- command -->` for shell commands),
/// and its lines appear in that file in a row, indentation aside.
#[test]
fn the_guide_quotes_its_code_verbatim() {
    let guide = read(&repo().join("docs/extending.md"));
    let lines: Vec<&str> = guide.lines().collect();
    let mut quoted = 0;
    let mut k = 0;
    while k < lines.len() {
        if !lines[k].trim_start().starts_with("```") {
            k += 1;
            continue;
        }
        let close = k
            + 1
            + lines[k + 1..]
                .iter()
                .position(|l| l.trim_start().starts_with("```"))
                .expect("an unclosed code block");
        let marker = lines[..k]
            .iter()
            .rev()
            .find(|l| !l.trim().is_empty())
            .map(|l| l.trim())
            .unwrap_or("");
        let block: Vec<&str> = lines[k + 1..close].iter().map(|l| l.trim()).collect();
        if marker != "<!-- command -->" {
            let path = marker
                .strip_prefix("<!-- quoted from ")
                .and_then(|m| m.strip_suffix(" -->"))
                .unwrap_or_else(|| panic!("line {}: a code block without its source", k + 1));
            let source = read(&repo().join(path));
            let source: Vec<&str> = source.lines().map(str::trim).collect();
            assert!(
                source.windows(block.len()).any(|w| w == block.as_slice()),
                "docs/extending.md line {}: not found verbatim in {path}",
                k + 1
            );
            quoted += 1;
        }
        k = close + 1;
    }
    assert!(quoted >= 8, "{quoted} quoted blocks");
}
