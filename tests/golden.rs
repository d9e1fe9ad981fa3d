//! Golden files: today's outputs of every identify path, and of evaluate and compensate, frozen
//! byte for byte.
//!
//! Each case runs the real binary (assert_cmd) from the crate root on fixed inputs in
//! tests/data/ (mostly tests/data/golden/, logs written once by `kincal simulate` with fixed
//! seeds and committed, so later changes to `simulate` do not move them) and compares with the
//! files in tests/golden/:
//!
//! - `NAME.stderr`: the summary and warnings on standard error;
//! - `NAME.stdout`: standard output, when the case writes anything there;
//! - `NAME.toml`: the calibrated robot file (`-o`), for identify cases that write one;
//! - `NAME.json`: the JSON report (`--report`), for identify cases.
//!
//! The exit status of every case is asserted too (the table below). Every case is run twice:
//! once as it comes (all cores) and once pinned to one core with `taskset -c 0`, where `taskset`
//! exists; both must give the golden bytes (kincal's thread count follows the cores it may run
//! on). `ur5_points_many.csv` has more than one chunk of measurements (2100 >
//! `solve::CHUNK_BLOCKS`), so its normal equations really are summed on two threads, and the
//! de/pso cases' populations are large enough to be evaluated on two threads.
//!
//! Normalised before comparing: only the path of the per-run temporary directory the outputs are
//! written to (replaced by `$OUT`). Nothing else varies today: the outputs carry no version,
//! commit, date or timing, and every input path is given relative to the crate root.
//!
//! After an intended change of output, regenerate the files with
//!
//! ```text
//! KINCAL_BLESS=1 cargo test --test golden
//! ```
//!
//! and name in the commit message which files changed and why. A file in tests/golden/ that no
//! case produces fails the test (delete it, or bless, which deletes it).

mod common;

use common::{kincal, root};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// One run of kincal: its name (the golden files' stem), its arguments (paths relative to the
/// crate root), whether it writes a calibrated file (`-o`) and a report (`--report`), and its
/// expected exit status.
struct Case {
    name: &'static str,
    args: &'static [&'static str],
    calibrated: bool,
    report: bool,
    status: i32,
}

const UR5: &str = "robots/ur5.toml";
const PUMA: &str = "robots/puma560.toml";
const IRB: &str = "robots/irb2000.toml";
const POINTS: &str = "tests/data/golden/ur5_points.csv";
const TOUCHES: &str = "tests/data/golden/puma_touches.csv";

/// An identify case that writes both the calibrated file and the report.
const fn identify(name: &'static str, args: &'static [&'static str]) -> Case {
    Case {
        name,
        args,
        calibrated: true,
        report: true,
        status: 0,
    }
}

/// A case whose outputs are standard output and standard error only.
const fn plain(name: &'static str, args: &'static [&'static str]) -> Case {
    Case {
        name,
        args,
        calibrated: false,
        report: false,
        status: 0,
    }
}

const CASES: &[Case] = &[
    // Points and poses, lm, the three base modes.
    identify(
        "points_lm",
        &[
            "identify", "--robot", UR5, "--train", "0.75", "--seed", "3", POINTS,
        ],
    ),
    identify(
        "points_lm_many",
        &[
            "identify",
            "--robot",
            UR5,
            "tests/data/golden/ur5_points_many.csv",
        ],
    ),
    identify(
        "poses_lm",
        &[
            "identify",
            "--robot",
            UR5,
            "tests/data/golden/ur5_poses.csv",
        ],
    ),
    identify(
        "points_base_register",
        &["identify", "--robot", UR5, "--base", "register", POINTS],
    ),
    identify(
        "points_motta",
        &["identify", "--robot", UR5, "--damping", "motta", POINTS],
    ),
    // The controller's own model from its reported TCP (Motta): the base is the robot file's.
    identify(
        "controller_fixed_base",
        &[
            "identify",
            "--robot",
            IRB,
            "--base",
            "fixed",
            "tests/data/golden/irb2000_tcp.csv",
        ],
    ),
    // The linear step and ridge.
    identify(
        "points_linear",
        &["identify", "--robot", UR5, "--solver", "linear", POINTS],
    ),
    identify(
        "points_ridge",
        &[
            "identify", "--robot", UR5, "--solver", "linear", "--ridge", "1e-3", POINTS,
        ],
    ),
    // The metaheuristics on small budgets (the first three end worse than the start; with
    // --allow-worse they still write the calibrated file), and one polished by lm.
    identify(
        "points_de",
        &[
            "identify",
            "--robot",
            UR5,
            "--solver",
            "de",
            "--population",
            "20",
            "--iterations",
            "8",
            "--seed",
            "5",
            "--allow-worse",
            POINTS,
        ],
    ),
    identify(
        "points_pso",
        &[
            "identify",
            "--robot",
            UR5,
            "--solver",
            "pso",
            "--population",
            "20",
            "--iterations",
            "8",
            "--seed",
            "5",
            "--allow-worse",
            POINTS,
        ],
    ),
    identify(
        "points_abc",
        &[
            "identify",
            "--robot",
            UR5,
            "--solver",
            "abc",
            "--population",
            "10",
            "--iterations",
            "8",
            "--seed",
            "5",
            "--allow-worse",
            POINTS,
        ],
    ),
    identify(
        "points_gsa_polish",
        &[
            "identify",
            "--robot",
            UR5,
            "--solver",
            "gsa",
            "--population",
            "12",
            "--iterations",
            "6",
            "--seed",
            "5",
            "--polish",
            POINTS,
        ],
    ),
    // A metaheuristic refused as worse than the start: exit 2, report only.
    Case {
        name: "points_pso_worse",
        args: &[
            "identify",
            "--robot",
            UR5,
            "--solver",
            "pso",
            "--population",
            "12",
            "--iterations",
            "4",
            "--seed",
            "5",
            POINTS,
        ],
        calibrated: true,
        report: true,
        status: 2,
    },
    // Error-model terms and a robust loss.
    identify(
        "points_model_harmonics",
        &[
            "identify",
            "--robot",
            UR5,
            "--model",
            "geometric+harmonics:1@2-3",
            POINTS,
        ],
    ),
    identify(
        "points_huber",
        &[
            "identify",
            "--robot",
            UR5,
            "--loss",
            "huber",
            "tests/data/golden/ur5_points_outlier.csv",
        ],
    ),
    // Touches: known, oriented and unknown planes, lm and the plane-linear models.
    identify(
        "touches_known_lm",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_known.toml",
            TOUCHES,
        ],
    ),
    identify(
        "touches_oriented_lm",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_oriented.toml",
            TOUCHES,
        ],
    ),
    identify(
        "touches_unknown_lm",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_general.toml",
            TOUCHES,
        ],
    ),
    identify(
        "touches_known_linear",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_known.toml",
            "--solver",
            "linear",
            TOUCHES,
        ],
    ),
    identify(
        "touches_oriented_linear",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_oriented.toml",
            "--solver",
            "linear",
            TOUCHES,
        ],
    ),
    identify(
        "touches_unknown_linear",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_general.toml",
            "--solver",
            "linear",
            TOUCHES,
        ],
    ),
    identify(
        "touches_known_huber",
        &[
            "identify",
            "--robot",
            PUMA,
            "--planes",
            "tests/data/planes_known.toml",
            "--loss",
            "huber",
            TOUCHES,
        ],
    ),
    // The calibrated file on standard output (no -o).
    Case {
        name: "points_lm_stdout",
        args: &["identify", "--robot", UR5, POINTS],
        calibrated: false,
        report: false,
        status: 0,
    },
    // evaluate: text and JSON, points (with the identify split) and touches.
    plain(
        "evaluate_points",
        &[
            "evaluate",
            "--robot",
            UR5,
            "--calibrated",
            "tests/data/golden/ur5_calibrated.toml",
            "--train",
            "0.75",
            "--seed",
            "3",
            POINTS,
        ],
    ),
    plain(
        "evaluate_points_json",
        &[
            "evaluate",
            "--robot",
            UR5,
            "--calibrated",
            "tests/data/golden/ur5_calibrated.toml",
            "--json",
            POINTS,
        ],
    ),
    plain(
        "evaluate_touches",
        &[
            "evaluate",
            "--robot",
            PUMA,
            "--calibrated",
            "tests/data/golden/puma_calibrated.toml",
            "--planes",
            "tests/data/planes_known.toml",
            TOUCHES,
        ],
    ),
    plain(
        "evaluate_touches_json",
        &[
            "evaluate",
            "--robot",
            PUMA,
            "--calibrated",
            "tests/data/golden/puma_calibrated.toml",
            "--planes",
            "tests/data/planes_known.toml",
            "--json",
            TOUCHES,
        ],
    ),
    // compensate: joint and pose methods, CSV and URScript.
    plain(
        "compensate_joint",
        &[
            "compensate",
            "--robot",
            "tests/data/golden/ur5_calibrated.toml",
            "tests/data/golden/ur5_targets.csv",
        ],
    ),
    plain(
        "compensate_pose",
        &[
            "compensate",
            "--robot",
            "tests/data/golden/ur5_calibrated.toml",
            "--method",
            "pose",
            "tests/data/golden/ur5_targets.csv",
        ],
    ),
    plain(
        "compensate_irb2000_urscript",
        &[
            "compensate",
            "--robot",
            "tests/data/compensate_irb2000_calibrated.toml",
            "--nominal",
            IRB,
            "--format",
            "urscript",
            "tests/data/compensate_targets.csv",
        ],
    ),
];

/// Where the golden files are.
fn golden_dir() -> PathBuf {
    root().join("tests").join("golden")
}

/// Whether this run regenerates the golden files instead of comparing with them.
fn blessing() -> bool {
    std::env::var_os("KINCAL_BLESS").is_some_and(|v| !v.is_empty() && v != "0")
}

/// Whether `taskset` can pin a process to one core here.
fn have_taskset() -> bool {
    std::process::Command::new("taskset")
        .args(["-c", "0", "true"])
        .status()
        .is_ok_and(|s| s.success())
}

/// The outputs of one run of `case`, as (golden file name, normalised bytes), and its status.
fn run(case: &Case, one_core: bool) -> (Vec<(String, Vec<u8>)>, i32) {
    let out = tempfile::tempdir().unwrap();
    let cal = out.path().join("calibrated.toml");
    let rep = out.path().join("report.json");
    let mut args: Vec<String> = case.args.iter().map(|a| a.to_string()).collect();
    if case.calibrated {
        args.extend(["-o".into(), cal.display().to_string()]);
    }
    if case.report {
        args.extend(["--report".into(), rep.display().to_string()]);
    }
    let output = if one_core {
        let bin = assert_cmd::cargo::cargo_bin("kincal");
        std::process::Command::new("taskset")
            .args(["-c", "0"])
            .arg(bin)
            .args(&args)
            .current_dir(root())
            .output()
            .unwrap()
    } else {
        kincal().args(&args).current_dir(root()).output().unwrap()
    };
    let dir = out.path().display().to_string();
    let norm = |bytes: &[u8]| -> Vec<u8> {
        String::from_utf8(bytes.to_vec())
            .expect("kincal writes UTF-8")
            .replace(&dir, "$OUT")
            .into_bytes()
    };
    let mut files = vec![(format!("{}.stderr", case.name), norm(&output.stderr))];
    if !output.stdout.is_empty() {
        files.push((format!("{}.stdout", case.name), norm(&output.stdout)));
    }
    if case.calibrated && cal.exists() {
        files.push((
            format!("{}.toml", case.name),
            norm(&std::fs::read(&cal).unwrap()),
        ));
    }
    if case.report && rep.exists() {
        files.push((
            format!("{}.json", case.name),
            norm(&std::fs::read(&rep).unwrap()),
        ));
    }
    (files, output.status.code().unwrap_or(-1))
}

/// The first line where `got` and `want` differ, for the failure message.
fn first_difference(got: &[u8], want: &[u8]) -> String {
    let (g, w) = (String::from_utf8_lossy(got), String::from_utf8_lossy(want));
    let (mut gl, mut wl) = (g.lines(), w.lines());
    for n in 1.. {
        match (gl.next(), wl.next()) {
            (Some(a), Some(b)) if a == b => continue,
            (None, None) => return "only in line endings".into(),
            (a, b) => {
                return format!(
                    "line {n}:\n    golden: {}\n    now:    {}",
                    b.unwrap_or("<end of file>"),
                    a.unwrap_or("<end of file>")
                )
            }
        }
    }
    unreachable!()
}

#[test]
fn outputs_match_the_golden_files() {
    let bless = blessing();
    let dir = golden_dir();
    if bless {
        std::fs::create_dir_all(&dir).unwrap();
    }
    let pin = have_taskset();
    if !pin {
        eprintln!("golden: no taskset here, so the one-core runs are skipped");
    }
    let mut produced = BTreeSet::new();
    let mut failures = Vec::new();
    for case in CASES {
        let (files, status) = run(case, false);
        if status != case.status {
            failures.push(format!(
                "{}: exit status {status}, expected {}; stderr:\n{}",
                case.name,
                case.status,
                String::from_utf8_lossy(&files[0].1)
            ));
            continue;
        }
        if pin {
            let (one, one_status) = run(case, true);
            if one_status != status || one != files {
                let diff = files
                    .iter()
                    .zip(&one)
                    .find(|(a, b)| a != b)
                    .map_or("a different set of files".to_string(), |(a, b)| {
                        format!("{}: {}", a.0, first_difference(&b.1, &a.1))
                    });
                failures.push(format!(
                    "{}: one core and all cores differ ({diff})",
                    case.name
                ));
            }
        }
        for (name, bytes) in files {
            let path = dir.join(&name);
            produced.insert(name.clone());
            if bless {
                std::fs::write(&path, &bytes).unwrap();
                continue;
            }
            match std::fs::read(&path) {
                Ok(want) if want == bytes => {}
                Ok(want) => failures.push(format!(
                    "{name} differs from tests/golden/{name}, {}",
                    first_difference(&bytes, &want)
                )),
                Err(_) => failures.push(format!("{name}: no tests/golden/{name}")),
            }
        }
    }
    for stale in stale_files(&dir, &produced) {
        if bless {
            std::fs::remove_file(dir.join(&stale)).unwrap();
        } else {
            failures.push(format!(
                "tests/golden/{stale} belongs to no case (a file the run no longer writes?)"
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} golden mismatch(es); after an intended change run `KINCAL_BLESS=1 cargo test --test \
         golden` and name the changed files in the commit:\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
}

/// The files in `dir` that no case produced.
fn stale_files(dir: &Path, produced: &BTreeSet<String>) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !produced.contains(n))
        .collect();
    out.sort();
    out
}
