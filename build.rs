//! Puts the git commit into `kincal --version` when built from a git checkout: the environment
//! variable KINCAL_VERSION is "0.1.0 (commit abc1234)", or plain "0.1.0" when git or the
//! repository is absent (a crate tarball, `cargo install` from a copy). Runs only `git`, locally.
//!
//! On Linux with glibc it also links the `kincal` binary statically (a static PIE), when the C
//! compiler finds glibc's and libgcc's static archives: see [`static_binary`].

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let version = env!("CARGO_PKG_VERSION");
    let full = match git(&["rev-parse", "--short", "HEAD"]) {
        Some(commit) => {
            // Rebuild when HEAD moves (a commit, a checkout); works in worktrees too.
            if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
                println!("cargo:rerun-if-changed={dir}/HEAD");
                println!("cargo:rerun-if-changed={dir}/logs/HEAD");
            }
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some();
            format!(
                "{version} (commit {commit}{})",
                if dirty { ", modified" } else { "" }
            )
        }
        None => version.to_string(),
    };
    println!("cargo:rustc-env=KINCAL_VERSION={full}");
    static_binary();
}

/// The libraries rustc links a Linux glibc binary with (std's `-lgcc_s -lutil -lrt -lpthread -lm
/// -ldl -lc`), each with the static archive that stands for it: libgcc_s's unwinder is
/// libgcc_eh.a, as in rustc's own `crt-static` link.
const STATIC_LIBS: [(&str, &str); 7] = [
    ("gcc_s", "libgcc_eh.a"),
    ("util", "libutil.a"),
    ("rt", "librt.a"),
    ("pthread", "libpthread.a"),
    ("m", "libm.a"),
    ("dl", "libdl.a"),
    ("c", "libc.a"),
];

/// Link the `kincal` binary (not the tests, benches or examples, and no library) as a static
/// PIE on Linux with glibc.
///
/// Why: the small identify is a few milliseconds, and a dynamic binary spends a large part of it
/// in the loader: mapping libgcc_s, libm and libc, binding their symbols, relocating them, and
/// libgcc_s's constructor probing the CPU with `cpuid` (a VM exit of about 6 us each on a virtual
/// machine). Measured on the 2-core VM of docs/benchmarks.md (`perf stat -r 40`, alternating):
/// `kincal --version` 0.80-0.94 ms CPU and 154 page faults static, 1.18-1.43 ms and 206 dynamic;
/// the README's identify about 0.5 ms less CPU. A static PIE keeps address randomisation.
///
/// How: rustc's own way, `-C target-feature=+crt-static`, is a flag for every crate, and on a
/// build without `--target` it reaches the proc-macro crates (serde's and clap's derives), which
/// rustc then refuses to build. So the binary's link alone is changed (`rustc-link-arg-bins`):
/// `-static-pie`, and a directory, searched first, where each library rustc names resolves to
/// its static archive (a link to the archive the C compiler finds). rustc's math, unwinding and
/// std code are the same as in the dynamic binary; glibc selects the same CPU-specific functions
/// (its IFUNCs) in both, so the numbers are the same bytes.
///
/// Skipped (the dynamic binary, as before) when cross-compiling, off Linux glibc, with a linker
/// of the user's choice (`target.*.linker`, `-C linker`), when an archive or glibc's static-PIE
/// start file is missing (e.g. no static glibc installed), when the C compiler fails to link a
/// static PIE of an empty program, or with `KINCAL_DYNAMIC=1` in the environment. The start file
/// and the archives are watched: installing or removing static glibc runs the probe again.
fn static_binary() {
    println!("cargo:rerun-if-env-changed=KINCAL_DYNAMIC");
    println!("cargo:rerun-if-env-changed=CC");
    let var = |k: &str| std::env::var(k).unwrap_or_default();
    let chosen_linker = std::env::var_os("RUSTC_LINKER").is_some()
        || var("CARGO_ENCODED_RUSTFLAGS")
            .split('\u{1f}')
            .any(|f| f.contains("linker="));
    if var("CARGO_CFG_TARGET_OS") != "linux"
        || var("CARGO_CFG_TARGET_ENV") != "gnu"
        || var("TARGET") != var("HOST")
        || chosen_linker
        || std::env::var_os("KINCAL_DYNAMIC").is_some_and(|v| !v.is_empty() && v != "0")
    {
        return;
    }
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    // `cc -print-file-name=F` prints F's path, or F alone when the compiler does not find it.
    let find = |file: &str| -> Option<PathBuf> {
        let out = Command::new(&cc)
            .arg(format!("-print-file-name={file}"))
            .output()
            .ok()?;
        let p = PathBuf::from(String::from_utf8(out.stdout).ok()?.trim());
        (out.status.success() && p.is_absolute() && p.is_file()).then_some(p)
    };
    let Some(start) = find("rcrt1.o") else {
        return;
    };
    println!("cargo:rerun-if-changed={}", start.display());
    let mut archives = Vec::new();
    for (name, archive) in STATIC_LIBS {
        match find(archive) {
            Some(p) => {
                println!("cargo:rerun-if-changed={}", p.display());
                archives.push((name, p));
            }
            None => return,
        }
    }
    let Some(out) = std::env::var_os("OUT_DIR") else {
        return;
    };
    let out = Path::new(&out);
    if !links_static_pie(&cc, out) {
        return;
    }
    let dir = out.join("static-libs");
    if link_archives(&dir, &archives).is_err() {
        return;
    }
    println!("cargo:rustc-link-arg-bins=-static-pie");
    println!("cargo:rustc-link-arg-bins=-L{}", dir.display());
    // As rustc's crt-static link ends: the unwinder and libgcc after libc, for linkers that
    // resolve archives in command-line order (GNU ld; lld does not need it).
    for lib in ["-lgcc_eh", "-lgcc", "-lc"] {
        println!("cargo:rustc-link-arg-bins={lib}");
    }
}

/// Whether `cc` links an empty C program as a static PIE (in `out`): the files being there does
/// not show that the compiler and linker can (GCC before 8 cannot).
fn links_static_pie(cc: &str, out: &Path) -> bool {
    let src = out.join("static-pie-probe.c");
    let bin = out.join("static-pie-probe");
    if std::fs::write(&src, "int main(void) { return 0; }\n").is_err() {
        return false;
    }
    let ok = Command::new(cc)
        .arg("-static-pie")
        .arg("-o")
        .arg(&bin)
        .arg(&src)
        .output()
        .is_ok_and(|o| o.status.success());
    let _ = std::fs::remove_file(&src);
    let _ = std::fs::remove_file(&bin);
    ok
}

/// Make `dir` hold `lib<name>.a` linked to each archive.
#[cfg(unix)]
fn link_archives(dir: &Path, archives: &[(&str, PathBuf)]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, target) in archives {
        let link = dir.join(format!("lib{name}.a"));
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(target, &link)?;
    }
    Ok(())
}

/// Not reached off Unix (the target is Linux and the host the target).
#[cfg(not(unix))]
fn link_archives(_: &Path, _: &[(&str, PathBuf)]) -> std::io::Result<()> {
    Err(std::io::Error::other("not a Unix host"))
}
