//! Set-up shared by the integration tests (`mod common;` in each): where the robot library and
//! tests/data/ are, the kincal binary as an assert_cmd `Command`, runs that capture its output,
//! JSON files, and `kincal sync` on two streams.
//!
//! Each test file uses only some of these, hence the `dead_code` allowance.
#![allow(dead_code)]

pub mod model_truth;

use assert_cmd::assert::Assert;
use assert_cmd::Command;
use kincal::robot::Robot;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Output;

/// The crate root: where Cargo.toml, robots/ and tests/data/ are.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Absolute path of `name` in tests/data/.
pub fn data_path(name: &str) -> PathBuf {
    root().join("tests").join("data").join(name)
}

/// Absolute path of `name` in tests/data/, as a command-line argument.
pub fn data_arg(name: &str) -> String {
    data_path(name).display().to_string()
}

/// Absolute path of the robot file `name` in the robot library (robots/).
pub fn robot_path(name: &str) -> PathBuf {
    root().join("robots").join(name)
}

/// Absolute path of the robot file `name` in robots/, as a command-line argument.
pub fn robot_arg(name: &str) -> String {
    robot_path(name).display().to_string()
}

/// The robot file at `path`, which must read.
pub fn load_robot(path: impl AsRef<Path>) -> Robot {
    Robot::from_file(path.as_ref()).unwrap()
}

/// The robot file `name` of the robot library (robots/), which must read.
pub fn library_robot(name: &str) -> Robot {
    load_robot(robot_path(name))
}

/// The kincal binary cargo built, ready for arguments.
pub fn kincal() -> Command {
    Command::cargo_bin("kincal").unwrap()
}

/// Runs kincal with `args`: its exit status (-1 if it has none), stdout and stderr.
pub fn run_kincal(args: &[&str]) -> (i32, String, String) {
    let out = kincal().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// Asserts that a finished run of kincal succeeded (showing `what` and its stderr if not), and
/// returns its stdout.
pub fn success_stdout(out: Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs kincal with `args`, asserts that it succeeds and returns its stdout.
pub fn stdout_of(args: &[&str]) -> String {
    success_stdout(kincal().args(args).output().unwrap(), &format!("{args:?}"))
}

/// Runs kincal with `args`, asserts that it succeeds and parses its stdout as JSON.
pub fn stdout_json(args: &[&str]) -> serde_json::Value {
    let out = stdout_of(args);
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// The stdout of an assert_cmd run, as text.
pub fn stdout_text(a: &Assert) -> String {
    String::from_utf8(a.get_output().stdout.clone()).unwrap()
}

/// The stderr of an assert_cmd run, as text.
pub fn stderr_text(a: &Assert) -> String {
    String::from_utf8(a.get_output().stderr.clone()).unwrap()
}

/// The JSON file at `path` (a report, a truth file).
pub fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Root mean square of `v`.
pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Runs `kincal sync --robot ROBOT --joints JOINTS --tracker TRACKER [-o OUT]`, asserts that it
/// succeeds and returns its stdout and stderr.
pub fn sync_ok(
    robot: impl AsRef<OsStr>,
    joints: &Path,
    tracker: &Path,
    out: Option<&Path>,
) -> (String, String) {
    let mut cmd = kincal();
    cmd.arg("sync")
        .arg("--robot")
        .arg(robot)
        .arg("--joints")
        .arg(joints)
        .arg("--tracker")
        .arg(tracker);
    if let Some(o) = out {
        cmd.arg("-o").arg(o);
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    (String::from_utf8(out.stdout).unwrap(), err)
}

/// The clock offset (s) that `kincal sync` reports on stderr as "clock offset X ...".
pub fn clock_offset(stderr: &str) -> f64 {
    stderr
        .split("clock offset ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .unwrap()
        .parse()
        .unwrap()
}

/// The log lines of the outliers an `identify --report` lists (`outliers.rows`), in log order.
pub fn outlier_lines(report: &serde_json::Value) -> Vec<u64> {
    let mut lines: Vec<u64> = report["outliers"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["line"].as_u64().unwrap())
        .collect();
    lines.sort_unstable();
    lines
}
