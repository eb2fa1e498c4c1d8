//! `shearcell sweep` and `shearcell report` on a tiny sweep
//! (`tests/scenes/sweep-tiny.toml`): results.csv holds what the points'
//! summaries hold, a second run skips the finished points, and the report's
//! slope table is what a weighted fit of results.csv gives.

use serde_json::Value;
use shearcell_app::report;
use shearcell_app::sweep::{Options, ResultsTable, Sweep};
use std::path::{Path, PathBuf};

fn sweep_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sweep-tiny.toml")
}

struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn summary(dir: &Path, id: &str) -> Value {
    let path = dir.join("points").join(id).join("summary.json");
    serde_json::from_str(&std::fs::read_to_string(&path).expect("summary")).expect("json")
}

/// The weighted least-squares slope of `(x, y, sigma)` and its standard error.
fn fit(points: &[(f64, f64, f64)]) -> (f64, f64) {
    let w: Vec<f64> = points.iter().map(|p| 1.0 / (p.2 * p.2)).collect();
    let sum = |f: &dyn Fn(usize) -> f64| (0..points.len()).map(|i| w[i] * f(i)).sum::<f64>();
    let (s, sx, sy) = (sum(&|_| 1.0), sum(&|i| points[i].0), sum(&|i| points[i].1));
    let sxx = sum(&|i| points[i].0 * points[i].0);
    let sxy = sum(&|i| points[i].0 * points[i].1);
    let d = s * sxx - sx * sx;
    ((s * sxy - sx * sy) / d, (s / d).sqrt())
}

#[test]
fn sweep_writes_results_resumes_and_reports() {
    let tmp = TempDir(std::env::temp_dir().join(format!("shearcell-sweep-{}", std::process::id())));
    let out = tmp.0.join("tiny");
    let study = Sweep::load(&sweep_file()).expect("valid sweep file");
    assert_eq!(study.points.len(), 4);
    let opts = Options {
        out: out.clone(),
        threads: Some(2),
        quiet: true,
        interrupt: None,
    };
    let first = study.run(&opts).expect("sweep runs");
    assert!(first.failed.is_empty(), "{:?}", first.failed);
    assert_eq!((first.ran, first.skipped), (4, 0));

    // results.csv: one row per point, the axes, then every quantity's mean and
    // error exactly as in the point's summary.json.
    let table = ResultsTable::read(&out.join("results.csv")).expect("results.csv");
    assert_eq!(&table.header[..3], ["id", "nu", "gdot"]);
    assert_eq!(table.rows.len(), 4);
    for (row, point) in table.rows.iter().zip(&study.points) {
        assert_eq!(table.text(row, "id"), Some(point.id.as_str()));
        let s = summary(&out, &point.id);
        assert_eq!(s["complete"], Value::Bool(true));
        let quantities = s["quantities"].as_object().expect("quantities");
        assert!(quantities.len() > 10);
        for (name, q) in quantities {
            for part in ["mean", "stderr"] {
                let column = format!("{name}_{part}");
                assert_eq!(
                    table.number(row, &column),
                    q[part].as_f64(),
                    "{}: {column}",
                    point.id
                );
            }
            let plateau = q["plateau"].as_bool().map(|b| b.to_string());
            let column = format!("{name}_plateau");
            assert_eq!(
                table.text(row, &column),
                plateau.as_deref(),
                "{}: {column}",
                point.id
            );
        }
        let nu = s["config"]["system"]["solids_fraction"].as_f64();
        assert_eq!(table.number(row, "config.system.solids_fraction"), nu);
        // The theory and the rigid limit beside the results.
        for column in [
            "theory.p_yy_reduced",
            "rigid_limit.shear_rate_times_contact_time",
        ] {
            let key: Vec<&str> = column.split('.').collect();
            assert_eq!(
                table.number(row, column),
                s[key[0]][key[1]].as_f64(),
                "{column}"
            );
        }
        assert!(table.number(row, "theory.p_yy_reduced").is_some());
        assert_eq!(table.number(row, "nu"), nu);
        assert_eq!(
            table.number(row, "stress_kinetic_yy_mean"),
            s["tensors"]["stress_kinetic"]["mean"][1][1].as_f64()
        );
    }
    // The override gave one point a longer run.
    let longer = summary(&out, "nu-0.2_gdot-2.0");
    assert_eq!(
        longer["config"]["run"]["production_strain"].as_f64(),
        Some(12.0)
    );

    // A second invocation finds every point finished and runs nothing; a point
    // whose summary is gone (or incomplete) runs again.
    let before =
        std::fs::read_to_string(out.join("points/nu-0.3_gdot-1.0/summary.json")).expect("read");
    let second = study.run(&opts).expect("resume");
    assert_eq!((second.ran, second.skipped), (0, 4));
    let after =
        std::fs::read_to_string(out.join("points/nu-0.3_gdot-1.0/summary.json")).expect("read");
    assert_eq!(before, after);
    std::fs::remove_file(out.join("points/nu-0.2_gdot-1.0/summary.json")).expect("remove");
    let third = study.run(&opts).expect("rerun one");
    assert_eq!((third.ran, third.skipped), (1, 3));

    // The report: every figure as SVG and PNG, and a slope table that matches a
    // weighted fit of ln(pressure) against ln(gdot) from results.csv.
    let report_dir = out.join("report");
    let written = report::write(&out, &report_dir).expect("report");
    let stems = [
        "fig1-e0.8",
        "fig2-n1",
        "fig3-R",
        "fig4-pyy",
        "fig5-pxy",
        "fig6-friction",
    ];
    for stem in stems {
        for ext in ["svg", "png"] {
            let path = report_dir.join(format!("{stem}.{ext}"));
            let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{} missing or empty", path.display());
        }
    }
    assert_eq!(written.figures.len(), stems.len());
    let md = std::fs::read_to_string(&written.markdown).expect("report.md");
    let table = ResultsTable::read(&out.join("results.csv")).expect("results.csv");
    for nu in [0.2, 0.3] {
        let points: Vec<(f64, f64, f64)> = table
            .rows
            .iter()
            .filter(|r| table.number(r, "nu") == Some(nu))
            .map(|r| {
                let p = table.number(r, "pressure_mean").expect("pressure");
                let e = table.number(r, "pressure_stderr").expect("error");
                (table.number(r, "gdot").expect("gdot").ln(), p.ln(), e / p)
            })
            .collect();
        assert_eq!(points.len(), 2);
        let (slope, error) = fit(&points);
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| e = 0.8 | {nu} |")))
            .unwrap_or_else(|| panic!("no slope row for nu = {nu} in\n{md}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        assert_eq!(cells[3], format!("{slope:.4}"), "{row}");
        assert_eq!(cells[4], format!("{error:.4}"), "{row}");
        assert_eq!(cells[6], "2", "{row}");
        // Two rates leave the fit no degree of freedom.
        assert_eq!(cells[5], "–", "{row}");
    }
    // With solids fractions 0.2 and 0.3 only, no series has three, so none
    // can have a minimum inside its range: the paper's minimum near 0.15 is
    // not tested, not reproduced.
    let minimum = md
        .lines()
        .find(|l| l.contains("Minimum of p_yy*"))
        .unwrap_or_else(|| panic!("no minimum finding in\n{md}"));
    assert!(
        minimum.contains("**: No data (0 of 0 (law, gdot) series")
            && !minimum.contains("at an end"),
        "{minimum}"
    );
    // Nor the slopes at the paper's ends of nu (0.5 and 0.025): no such
    // findings from 0.2 and 0.3.
    assert!(!md.contains("- **Slope at nu ="), "{md}");
    // The first normal-stress difference at low nu: 0.2 against 0.3.
    assert!(
        md.contains("(p_xx - p_yy)/p at nu = 0.2, gdot = 1 more than twice its largest value at nu = 0.3-0.5"),
        "{md}"
    );
    // Errors that did not level off are counted and named as lower bounds.
    let short: Vec<&str> = table
        .rows
        .iter()
        .filter(|r| table.text(r, "p_yy_reduced_plateau") == Some("false"))
        .map(|r| r[0].as_str())
        .collect();
    let note = format!(
        "The p_yy* errors of {} of 4 points did not level off",
        short.len()
    );
    assert_eq!(md.contains(&note), !short.is_empty(), "{note}:\n{md}");
    assert!(short.iter().all(|id| md.contains(id)), "{short:?}\n{md}");
    // A point that stopped is named, with why, not silently left out.
    let stopped = out.join("points").join("nu-0.4_gdot-1.0");
    std::fs::create_dir_all(&stopped).unwrap();
    let why = "step 11: particles 3 and 7 overlap by 0.2 diameters";
    std::fs::write(
        stopped.join("summary.json"),
        serde_json::json!({"complete": false, "stopped": why}).to_string(),
    )
    .unwrap();
    // And one the sweep planned that never started (no folder).
    let planned = out.join(shearcell_app::sweep::PLANNED_FILE);
    let ids = std::fs::read_to_string(&planned).expect("points.txt");
    assert_eq!(ids.lines().count(), 4, "{ids}");
    std::fs::write(&planned, format!("{ids}nu-0.5_gdot-1.0\n")).unwrap();
    let written = report::write(&out, &report_dir).expect("report");
    let md = std::fs::read_to_string(&written.markdown).expect("report.md");
    assert!(
        md.contains("**2 of 6 state points are not in `results.csv`**")
            && md.contains(&format!("- `nu-0.4_gdot-1.0`: stopped: {why}"))
            && md.contains("- `nu-0.5_gdot-1.0`: not run"),
        "{md}"
    );
}

#[test]
fn a_point_stopped_by_a_guard_leaves_its_summary_and_last_good_state() {
    let tmp =
        TempDir(std::env::temp_dir().join(format!("shearcell-sweep-fail-{}", std::process::id())));
    std::fs::create_dir_all(&tmp.0).unwrap();
    // An overlap limit no contact stays under: the point stops at its first.
    let tiny = std::fs::read_to_string(sweep_file()).unwrap();
    // One point, without the override (it names a shear rate left out).
    let text = tiny[..tiny.find("[[overrides]]").unwrap()]
        .replace(
            "run.warmup_strain = 2.0",
            "run.warmup_strain = 2.0\nrun.max_overlap = 1e-9",
        )
        .replace("values = [1.0, 2.0]", "values = [1.0]")
        .replace("values = [0.2, 0.3]", "values = [0.3]")
        .replace(
            "base = \"../../scenes/default.toml\"",
            &format!(
                "base = {:?}",
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/default.toml")
            ),
        );
    let file = tmp.0.join("fail.toml");
    std::fs::write(&file, text).unwrap();
    let study = Sweep::load(&file).expect("valid sweep file");
    let out = tmp.0.join("out");
    let opts = Options {
        out: out.clone(),
        threads: Some(1),
        quiet: true,
        interrupt: None,
    };
    let outcome = study.run(&opts).expect("the sweep runs");
    assert_eq!(outcome.failed.len(), 1);
    let why = format!("{:#}", outcome.failed[0].1);
    assert!(
        why.contains("overlap") && why.contains("marked incomplete"),
        "{why}"
    );
    let id = &study.points[0].id;
    let s = summary(&out, id);
    assert_eq!(s["complete"], Value::Bool(false));
    assert!(s["stopped"].as_str().unwrap().contains("overlap"), "{s}");
    // Its last good state beside it (here the state it started from: it
    // stopped before its first scan).
    let good = out.join("points").join(id).join("last_good_state.json");
    assert!(
        good.exists() && why.contains("with its last good state"),
        "{why}"
    );
    // Not finished: the next invocation does not skip it (and it fails
    // again, the same way).
    let again = study.run(&opts).expect("the sweep runs");
    assert_eq!((again.skipped, again.failed.len()), (0, 1));
}

/// A results.csv made up for the report: e = 0.8 at nu = 0.1, 0.3 and 0.5
/// and shear rates 1 and 10, the pressure growing as gdot^slope(nu). Two
/// errors did not level off: the pressure's at nu = 0.3, gdot = 10 and
/// p_yy*'s at nu = 0.1, gdot = 1.
fn made_up_results(dir: &Path, slope: impl Fn(f64) -> f64) {
    let mut csv = String::from(
        "id,config.law.type,config.law.e,config.system.solids_fraction,\
         config.system.shear_rate,pressure_mean,pressure_stderr,pressure_plateau,\
         p_yy_reduced_mean,p_yy_reduced_stderr,p_yy_reduced_plateau\n",
    );
    for nu in [0.1, 0.3, 0.5] {
        for gdot in [1.0f64, 10.0] {
            let p = 2.0 * nu * gdot.powf(slope(nu));
            let levelled = (nu, gdot) != (0.3, 10.0);
            let p_yy_levelled = (nu, gdot) != (0.1, 1.0);
            csv.push_str(&format!(
                "nu-{nu}_gdot-{gdot},latching_spring,0.8,{nu},{gdot},{p},{},{levelled},\
                 {nu},{},{p_yy_levelled}\n",
                1e-3 * p,
                1e-2 * nu
            ));
        }
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("results.csv"), csv).unwrap();
}

#[test]
fn a_low_slope_at_high_nu_counts_only_below_the_mid_ranges() {
    let tmp =
        TempDir(std::env::temp_dir().join(format!("shearcell-slopes-{}", std::process::id())));
    let finding = |slope: &dyn Fn(f64) -> f64| {
        made_up_results(&tmp.0, slope);
        let written = report::write(&tmp.0, &tmp.0.join("report")).expect("report");
        let md = std::fs::read_to_string(written.markdown).unwrap();
        let line = |start: &str| {
            md.lines()
                .find(|l| l.starts_with(start))
                .unwrap_or_else(|| panic!("no `{start}` in\n{md}"))
                .to_string()
        };
        (line("- **Slope 2.0 for nu"), line("- **Slope at nu = 0.5"))
    };
    // Softness: every slope 1.97, well outside its error of about 0.0006.
    let (mid, end) = finding(&|_| 1.97);
    let md = std::fs::read_to_string(tmp.0.join("report/report.md")).unwrap();
    // The lower bounds: named, and marked in the Setup and slope tables.
    assert!(
        md.contains("The p_yy* errors of 1 of 6 points did not level off (lower bounds, † below): nu-0.1_gdot-1."),
        "{md}"
    );
    assert!(md.contains("| 0.1 | ") && md.contains("1.00 % † |"), "{md}");
    let slope_row = |nu: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| e = 0.8 | {nu} |")))
            .unwrap_or_else(|| panic!("no slope row at {nu}"))
            .to_string()
    };
    assert!(slope_row("0.3").contains(" †"), "{}", slope_row("0.3"));
    assert!(!slope_row("0.1").contains('†'), "{}", slope_row("0.1"));
    assert!(end.contains("(at nu = 0.1, 0.3: 1.970 ± 0."), "{end}");
    assert!(
        mid.contains("3 of them lie more than 2 standard errors below 2"),
        "{mid}"
    );
    assert!(end.contains("**: Not reproduced (0 of 1"), "{end}");
    // Enduring contacts: lower at nu = 0.5 than in the mid range.
    let (_, end) = finding(&|nu| if nu > 0.4 { 1.9 } else { 1.99 });
    assert!(end.contains("**: Reproduced (1 of 1"), "{end}");
}

#[test]
fn the_report_keeps_each_friction_coefficient_a_series_of_its_own() {
    let tmp = TempDir(std::env::temp_dir().join(format!("shearcell-mu-{}", std::process::id())));
    let mut csv = String::from(
        "id,config.law.type,config.law.e,config.law.mu,config.law.k1,config.law.kt,\
         config.system.solids_fraction,config.system.shear_rate,pressure_mean,pressure_stderr,\
         pressure_plateau\n",
    );
    // Two friction coefficients at the default K_t = (2/7) K1, and one of
    // them again at K_t = K1 / 2.
    for (mu, kt) in [(0.5, ""), (0.1, ""), (0.5, "5e5")] {
        for gdot in [1.0f64, 10.0] {
            let p = mu * gdot * gdot;
            csv.push_str(&format!(
                "mu-{mu}-{kt}_gdot-{gdot},latching_friction,0.8,{mu},1e6,{kt},0.3,{gdot},{p},{},true\n",
                1e-3 * p
            ));
        }
    }
    std::fs::create_dir_all(&tmp.0).unwrap();
    std::fs::write(tmp.0.join("results.csv"), csv).unwrap();
    let written = report::write(&tmp.0, &tmp.0.join("report")).expect("report");
    let md = std::fs::read_to_string(written.markdown).unwrap();
    assert!(
        md.contains("laws e = 0.8, mu = 0.1; e = 0.8, mu = 0.5; e = 0.8, mu = 0.5, kt/k1 = 0.5;"),
        "{md}"
    );
    for law in ["mu = 0.1", "mu = 0.5", "mu = 0.5, kt/k1 = 0.5"] {
        let row = format!("| e = 0.8, {law} | 0.3 | 2.0000 |");
        assert!(md.contains(&row), "no `{row}` in\n{md}");
    }
}
