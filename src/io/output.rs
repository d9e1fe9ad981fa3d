//! Outputs to stdout or to files that appear only when the whole run succeeds.
//!
//! A file output is written to a short hidden temporary beside it (`.kincal-PID-N.tmp`, so that
//! a legal 255-byte name still works) and moved into place on [`Output::commit`]. Inside a
//! [`Staging`] (the command line opens one per run) a commit only *stages* the output: it is
//! written fully, and every staged output is synced to disk (all at once: each but the last on a
//! thread of its own) and moved into place together by [`Staging::commit`] at the end of the
//! run, once every sync has finished;
//! a run that fails, or is interrupted by SIGINT or
//! SIGTERM, leaves none of its outputs and none of its temporaries. A device or pipe target
//! (`/dev/null`, a FIFO) gets its bytes at the commit instead of being replaced by a file.
//! [`check_distinct`] refuses, before a run starts, two outputs on one file or an output onto
//! one of the run's inputs.

use crate::error::{Error, Location, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, AtomicUsize, Ordering};
use std::sync::{Mutex, MutexGuard, Once};

/// Where an output goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OutputTarget {
    /// Standard output.
    Stdout,
    /// A file path.
    File(PathBuf),
}

impl OutputTarget {
    /// `None` or `-` is stdout.
    pub fn from_option(p: Option<&Path>) -> Self {
        match p {
            None => OutputTarget::Stdout,
            Some(p) if p.as_os_str() == "-" => OutputTarget::Stdout,
            Some(p) => OutputTarget::File(p.to_path_buf()),
        }
    }
}

/// One output waiting for [`Staging::commit`].
enum Staged {
    /// A complete temporary, its sync to disk (under way or done), and the path it is renamed
    /// to.
    Rename {
        tmp: PathBuf,
        dest: PathBuf,
        sync: Syncing,
    },
    /// The bytes for a device or pipe.
    Device { dest: PathBuf, bytes: Vec<u8> },
}

/// The sync to disk of a staged temporary: not begun (until the staging's commit), on a thread
/// of its own, or done (when no thread could be started, or it failed while writing).
enum Syncing {
    Pending(std::fs::File),
    Running(std::thread::JoinHandle<std::io::Result<()>>),
    Done(std::io::Result<()>),
}

impl Syncing {
    /// Start syncing `f` (`fsync`, then close) on a thread; if no thread can be started, sync
    /// here.
    fn start(f: std::fs::File) -> Syncing {
        // The file is shared with the thread so that it is still here to sync in place when
        // the thread cannot be spawned.
        let f = std::sync::Arc::new(f);
        let g = std::sync::Arc::clone(&f);
        match std::thread::Builder::new()
            .name("kincal-sync".into())
            .spawn(move || g.sync_all())
        {
            Ok(h) => Syncing::Running(h),
            Err(_) => Syncing::Done(f.sync_all()),
        }
    }

    /// Wait for the sync to finish (a pending one is synced here).
    fn wait(self) -> std::io::Result<()> {
        match self {
            Syncing::Pending(f) => f.sync_all(),
            Syncing::Done(r) => r,
            Syncing::Running(h) => h
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("the sync thread panicked"))),
        }
    }
}

/// The process-wide record of the temporaries on disk (removed on SIGINT/SIGTERM) and, while a
/// [`Staging`] is open, of the outputs waiting for its commit.
struct Registry {
    live: Vec<PathBuf>,
    staged: Option<Vec<(String, Staged)>>,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    live: Vec::new(),
    staged: None,
});

/// Numbers the temporaries of this process.
static TMP_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The registry, even after a panic elsewhere poisoned its lock (it holds only paths).
fn registry() -> MutexGuard<'static, Registry> {
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// Forget a temporary that was renamed or removed.
fn unregister(reg: &mut Registry, tmp: &Path) {
    reg.live.retain(|p| p != tmp);
}

/// Remove a temporary from disk and from the registry.
fn discard(tmp: &Path) {
    let mut reg = registry();
    let _ = std::fs::remove_file(tmp);
    unregister(&mut reg, tmp);
}

/// The exit status of a process ended by signal `sig` (128 + its number: 130 for SIGINT, 143
/// for SIGTERM).
pub fn signal_status(sig: i32) -> i32 {
    128 + sig
}

/// The signal (SIGINT or SIGTERM) that arrived, 0 before one does: set by the clean-up thread
/// before it waits for the registry's lock, so that a commit holding the lock (its syncs can
/// take seconds on a slow disk) renames nothing once the run has been interrupted.
static INTERRUPTED: AtomicI32 = AtomicI32::new(0);

/// Remove every live temporary of `reg` and exit with [`signal_status`] of `sig`.
fn exit_interrupted(reg: &Registry, sig: i32) -> ! {
    for p in &reg.live {
        let _ = std::fs::remove_file(p);
    }
    std::process::exit(signal_status(sig))
}

/// On SIGINT or SIGTERM remove every live temporary and exit with [`signal_status`]. Installed
/// once, by the first [`Staging::begin`].
fn install_signal_cleanup() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
            return;
        };
        let _ = std::thread::Builder::new()
            .name("kincal-signals".into())
            .spawn(move || {
                if let Some(sig) = signals.forever().next() {
                    INTERRUPTED.store(sig, Ordering::SeqCst);
                    // Holding the lock until exit: no temporary can be created or renamed after
                    // the clean-up. A commit under way sees INTERRUPTED after its syncs and
                    // exits the same way without renaming (commit_staged).
                    exit_interrupted(&registry(), sig);
                }
            });
    });
}

/// All-or-nothing outputs for one run: while it is open, [`Output::commit`] stages each output;
/// [`Staging::commit`] moves them all into place; dropping it without a commit removes them.
pub struct Staging {
    _private: (),
}

impl Staging {
    /// Open the run's staging (and arrange for SIGINT/SIGTERM to remove temporaries). The
    /// staging is process-wide: one run at a time (the binary runs one), and outputs committed
    /// from any thread while it is open join it.
    pub fn begin() -> Staging {
        install_signal_cleanup();
        registry().staged = Some(Vec::new());
        Staging { _private: () }
    }

    /// Move every staged output into place (see [`commit_staged`]) and close the staging.
    pub fn commit(self) -> Result<()> {
        commit_staged()
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        let mut reg = registry();
        if let Some(staged) = reg.staged.take() {
            for (_, s) in staged {
                if let Staged::Rename { tmp, .. } = s {
                    let _ = std::fs::remove_file(&tmp);
                    unregister(&mut reg, &tmp);
                }
            }
        }
    }
}

/// Move the outputs staged so far into place, keeping the staging open (a run that ends in an
/// error but must still write, e.g. identify's report of a fit that did not converge, calls
/// this before returning the error). First every temporary's sync is waited for, then devices
/// and pipes are written, then every temporary is renamed; if a sync or a device write fails,
/// nothing more is written, no file is renamed and every temporary is removed.
///
/// Durability: each temporary is complete on disk (its `fsync` returned) before any output is
/// renamed over an existing file, so a crash at any moment leaves each output either its old
/// file or the new one whole, never a truncated or half-written one (the order of write, fsync,
/// rename that POSIX `rename` and `fsync` allow one to rely on; the syncs run at the same time,
/// and a journalling file system such as ext4 commits concurrent ones together).
pub fn commit_staged() -> Result<()> {
    let mut reg = registry();
    let Some(mut staged) = reg.staged.as_mut().map(std::mem::take) else {
        return Ok(());
    };
    let mut failure = None;
    // Every sync runs at once: each pending one but the last on a thread of its own, the last
    // on this thread, which would otherwise only wait. Issued together, the syncs of a
    // journalling file system such as ext4 can share one journal commit; each thread is one
    // fewer than a sync thread per output (a thread start costs this process about as much as
    // formatting a robot file).
    let pending: Vec<usize> = (staged.iter().enumerate())
        .filter(|(_, (_, s))| {
            matches!(
                s,
                Staged::Rename {
                    sync: Syncing::Pending(_),
                    ..
                }
            )
        })
        .map(|(i, _)| i)
        .collect();
    if let Some((&last, first)) = pending.split_last() {
        for &i in first.iter().chain([&last]) {
            if let Staged::Rename { sync, .. } = &mut staged[i].1 {
                if let Syncing::Pending(f) = std::mem::replace(sync, Syncing::Done(Ok(()))) {
                    *sync = if i == last {
                        Syncing::Done(f.sync_all())
                    } else {
                        Syncing::start(f)
                    };
                }
            }
        }
    }
    // The lock is held while waiting, so the signal thread waits too; a SIGINT or SIGTERM
    // meanwhile is seen here, after the syncs, and nothing is written or renamed: every
    // temporary is removed and the process exits as the signal thread would.
    for (name, s) in &mut staged {
        if let Staged::Rename { sync, .. } = s {
            let r = std::mem::replace(sync, Syncing::Done(Ok(()))).wait();
            if let Err(e) = r {
                failure.get_or_insert(Error::Io {
                    path: name.clone(),
                    source: e,
                });
            }
        }
    }
    let sig = INTERRUPTED.load(Ordering::SeqCst);
    if sig != 0 {
        exit_interrupted(&reg, sig);
    }
    for (name, s) in &staged {
        if failure.is_some() {
            break;
        }
        if let Staged::Device { dest, bytes } = s {
            let res = std::fs::OpenOptions::new()
                .write(true)
                .open(dest)
                .and_then(|mut f| f.write_all(bytes).and_then(|_| f.flush()));
            if let Err(e) = res {
                failure = Some(Error::Io {
                    path: name.clone(),
                    source: e,
                });
                break;
            }
        }
    }
    for (name, s) in staged {
        let Staged::Rename { tmp, dest, .. } = s else {
            continue;
        };
        let renamed = match failure {
            None => std::fs::rename(&tmp, &dest),
            Some(_) => Err(std::io::Error::other("not renamed")),
        };
        if let Err(e) = renamed {
            let _ = std::fs::remove_file(&tmp);
            failure.get_or_insert(Error::Io {
                path: name,
                source: e,
            });
        }
        unregister(&mut reg, &tmp);
    }
    failure.map_or(Ok(()), Err)
}

/// Refuse an output path that names a directory or a read-only file (exit status 2): nothing is
/// replaced. `name` is the path as given, for the message.
fn refuse_target(path: &Path, name: &str) -> Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => Err(Error::input(
            Location::file(name),
            "is a directory: name a file to write",
        )),
        Ok(m) if m.is_file() && m.permissions().readonly() => Err(Error::input(
            Location::file(name),
            "is read-only and is not replaced: make it writable or write elsewhere",
        )),
        _ => Ok(()),
    }
}

/// Where the bytes of an [`Output`] go until its commit.
enum Sink {
    Stdout(std::io::BufWriter<std::io::Stdout>),
    /// The temporary, and the path it is renamed to (the target, or the file a symbolic link
    /// names).
    File {
        writer: std::io::BufWriter<std::fs::File>,
        tmp: PathBuf,
        dest: PathBuf,
    },
    /// A device or pipe (`/dev/null`, a FIFO, `/dev/stdout`): renaming a temporary over it would
    /// replace it with a plain file, so the whole output is held until the commit.
    Held {
        dest: PathBuf,
        bytes: Vec<u8>,
    },
    /// After the commit or a failure.
    Done(std::io::Sink),
}

/// A buffered writer for one output. Dropping it without `commit` leaves no file behind.
pub struct Output {
    target: OutputTarget,
    sink: Sink,
}

impl Output {
    /// Open an output. For a file, a hidden temporary beside it is written instead (beside the
    /// file a symbolic link names, for a link); a device or a pipe gets the output at commit.
    /// A directory or a read-only file as the target is refused (exit status 2): nothing is
    /// replaced.
    pub fn create(target: OutputTarget) -> Result<Output> {
        let path = match &target {
            OutputTarget::Stdout => {
                return Ok(Output {
                    target,
                    sink: Sink::Stdout(std::io::BufWriter::new(std::io::stdout())),
                })
            }
            OutputTarget::File(p) => p.clone(),
        };
        let name = path.display().to_string();
        let dest = match std::fs::symlink_metadata(&path) {
            Ok(m) if m.file_type().is_symlink() => {
                std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone())
            }
            _ => path.clone(),
        };
        refuse_target(&dest, &name)?;
        if let Ok(m) = std::fs::metadata(&dest) {
            if !m.is_file() {
                return Ok(Output {
                    target,
                    sink: Sink::Held {
                        dest,
                        bytes: Vec::new(),
                    },
                });
            }
        }
        let dir = dest
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".kincal-{}-{n}.tmp", std::process::id()));
        let f = {
            let mut reg = registry();
            let f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)
                .map_err(|e| Error::Io {
                    path: name.clone(),
                    source: e,
                })?;
            reg.live.push(tmp.clone());
            f
        };
        Ok(Output {
            target,
            sink: Sink::File {
                writer: std::io::BufWriter::new(f),
                tmp,
                dest,
            },
        })
    }

    /// Write a whole text output and commit it.
    pub fn write_all(target: OutputTarget, text: &str) -> Result<()> {
        let mut o = Output::create(target)?;
        o.write_str(text)?;
        o.commit()
    }

    /// The name of the output for messages.
    pub fn name(&self) -> String {
        match &self.target {
            OutputTarget::Stdout => "<stdout>".into(),
            OutputTarget::File(p) => p.display().to_string(),
        }
    }

    /// Write text.
    pub fn write_str(&mut self, s: &str) -> Result<()> {
        let name = self.name();
        self.writer()
            .write_all(s.as_bytes())
            .map_err(|e| Error::Io {
                path: name,
                source: e,
            })
    }

    /// The underlying writer.
    pub fn writer(&mut self) -> &mut dyn Write {
        match &mut self.sink {
            Sink::Stdout(w) => w,
            Sink::File { writer, .. } => writer,
            Sink::Held { bytes, .. } => bytes,
            Sink::Done(w) => w,
        }
    }

    /// Finish the output: flush standard output; write a file's temporary fully, sync it and
    /// rename it into place (inside a [`Staging`]: stage it for the run's commit); write a
    /// device's or pipe's bytes (inside a staging: at the run's commit). On failure the
    /// temporary is removed.
    pub fn commit(mut self) -> Result<()> {
        let name = self.name();
        let io = |e: std::io::Error| Error::Io {
            path: name.clone(),
            source: e,
        };
        match std::mem::replace(&mut self.sink, Sink::Done(std::io::sink())) {
            Sink::Stdout(mut w) => w.flush().map_err(io),
            Sink::Done(_) => Ok(()),
            Sink::Held { dest, bytes } => {
                if let Some(staged) = registry().staged.as_mut() {
                    staged.push((name.clone(), Staged::Device { dest, bytes }));
                    return Ok(());
                }
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(&dest)
                    .and_then(|mut f| f.write_all(&bytes))
                    .map_err(io)
            }
            Sink::File { writer, tmp, dest } => {
                let written = writer.into_inner().map_err(|e| e.into_error());
                let f = match written {
                    Ok(f) => f,
                    Err(e) => {
                        discard(&tmp);
                        return Err(io(e));
                    }
                };
                let mut reg = registry();
                if let Some(staged) = reg.staged.as_mut() {
                    // Synced, before any rename, by the staging's commit.
                    let sync = Syncing::Pending(f);
                    staged.push((name.clone(), Staged::Rename { tmp, dest, sync }));
                    return Ok(());
                }
                drop(reg);
                if let Err(e) = f.sync_all() {
                    discard(&tmp);
                    return Err(io(e));
                }
                let mut reg = registry();
                let renamed = std::fs::rename(&tmp, &dest);
                if renamed.is_err() {
                    let _ = std::fs::remove_file(&tmp);
                }
                unregister(&mut reg, &tmp);
                renamed.map_err(io)
            }
        }
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        if let Sink::File { tmp, .. } =
            std::mem::replace(&mut self.sink, Sink::Done(std::io::sink()))
        {
            discard(&tmp);
        }
    }
}

/// Write a message to standard error, ignoring a closed or full standard error (a summary or a
/// warning must never turn a finished run into a crash).
pub fn eprint(text: &str) {
    let _ = std::io::stderr().write_all(text.as_bytes());
}

/// A file argument of one run, for [`check_distinct`].
#[derive(Debug, Clone, Copy)]
pub enum PathArg<'a> {
    /// An input: the flag (or argument name) and its value (`-` for standard input).
    Input(&'a str, &'a Path),
    /// An output: the flag and its value (`None` or `-` for standard output).
    Output(&'a str, Option<&'a Path>),
}

impl<'a> PathArg<'a> {
    /// An input flag, if it was given.
    pub fn given_input(flag: &'a str, p: Option<&'a Path>) -> Option<PathArg<'a>> {
        p.map(|p| PathArg::Input(flag, p))
    }
    /// An output flag, if it was given (its value may be `-`).
    pub fn given_output(flag: &'a str, p: Option<&'a Path>) -> Option<PathArg<'a>> {
        p.map(|p| PathArg::Output(flag, Some(p)))
    }
}

/// What a file argument refers to: standard input/output, a device (never a conflict), an
/// existing file (device and inode, so links and `./x` match), or a new file's absolute path.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    Std,
    Device,
    Existing(u64, u64),
    New(PathBuf),
}

fn identity(p: Option<&Path>) -> Identity {
    use std::os::unix::fs::MetadataExt;
    let Some(p) = p.filter(|p| p.as_os_str() != "-") else {
        return Identity::Std;
    };
    match std::fs::metadata(p) {
        Ok(m) if m.is_file() || m.is_dir() => Identity::Existing(m.dev(), m.ino()),
        Ok(_) => Identity::Device,
        Err(_) => {
            let parent = p
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            let dir = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
            Identity::New(dir.join(p.file_name().unwrap_or_default()))
        }
    }
}

/// A file argument for messages: its flag, its value, and whether it is an input.
fn shown<'a>(x: &PathArg<'a>) -> (&'a str, String, bool) {
    match x {
        PathArg::Input(f, p) => (f, p.display().to_string(), true),
        PathArg::Output(f, p) => (f, p.map_or("-".into(), |p| p.display().to_string()), false),
    }
}

/// The file an input argument reads: the argument itself, or, for `FILE#FRAGMENT` that names no
/// file while `FILE` does (a URDF with its tip link, `MODEL.urdf#tool0`), `FILE`.
fn input_file(p: &Path) -> &Path {
    if p.exists() {
        return p;
    }
    p.to_str()
        .and_then(|s| s.rsplit_once('#'))
        .map(|(file, _)| Path::new(file))
        .filter(|f| f.is_file())
        .unwrap_or(p)
}

/// Refuse, before anything runs, a run whose outputs would collide (exit status 2): two outputs
/// on one file, an output onto one of the run's inputs (it would destroy it), two outputs on
/// standard output, two inputs on standard input, or an output onto a directory or a read-only
/// file. Devices such as `/dev/null` are exempt.
pub fn check_distinct(args: &[PathArg]) -> Result<()> {
    let ids: Vec<(PathArg, Identity)> = args
        .iter()
        .map(|a| match a {
            PathArg::Input(_, p) => (*a, identity(Some(input_file(p)))),
            PathArg::Output(_, p) => (*a, identity(*p)),
        })
        .collect();
    for a in args {
        if let PathArg::Output(_, Some(p)) = a {
            if p.as_os_str() != "-" {
                refuse_target(p, &p.display().to_string())?;
            }
        }
    }
    for (i, (a, ia)) in ids.iter().enumerate() {
        for (b, ib) in &ids[..i] {
            if ia != ib || *ia == Identity::Device {
                continue;
            }
            let ((fa, pa, a_in), (fb, pb, b_in)) = (shown(a), shown(b));
            let msg = match (a_in, b_in, ia == &Identity::Std) {
                (true, true, true) => format!(
                    "{fb} and {fa} both read standard input: give one of them a file"
                ),
                (true, true, false) => continue,
                (false, false, true) => format!(
                    "{fb} and {fa} would both write to standard output: send one of them to a file"
                ),
                (false, false, false) => format!(
                    "{fb} {pb} and {fa} {pa} name the same file: give each output its own file"
                ),
                (_, _, true) => continue,
                (false, true, false) => format!(
                    "{fa} {pa} would overwrite {fb} {pb}, an input of this run: write the output elsewhere"
                ),
                (true, false, false) => format!(
                    "{fb} {pb} would overwrite {fa} {pa}, an input of this run: write the output elsewhere"
                ),
            };
            return Err(Error::Usage(msg));
        }
    }
    Ok(())
}
#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::FileTypeExt;

    #[test]
    fn a_named_pipe_stays_a_pipe_and_gets_the_output() {
        // Renaming a temporary over a device or pipe (`-o /dev/null`) would replace it with a
        // plain file; a FIFO stands in for /dev/null here.
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(
            made.map(|s| s.success()).unwrap_or(false),
            "mkfifo (coreutils) failed"
        );
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(&fifo).unwrap())
        };
        Output::write_all(OutputTarget::File(fifo.clone()), "a,b\n1,2\n").unwrap();
        assert_eq!(reader.join().unwrap(), "a,b\n1,2\n");
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    }

    #[test]
    fn a_symbolic_link_keeps_pointing_at_the_file_it_names() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("real.csv");
        let link = dir.path().join("link.csv");
        std::fs::write(&file, "old\n").unwrap();
        std::os::unix::fs::symlink(&file, &link).unwrap();
        Output::write_all(OutputTarget::File(link.clone()), "new\n").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "new\n");
    }

    #[test]
    fn an_input_with_a_fragment_is_its_file() {
        let dir = tempfile::tempdir().unwrap();
        let urdf = dir.path().join("arm.urdf");
        std::fs::write(&urdf, "<robot/>").unwrap();
        let arg = dir.path().join("arm.urdf#tool0");
        let e = check_distinct(&[
            PathArg::Input("--robot", &arg),
            PathArg::Output("-o", Some(&urdf)),
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("would overwrite"), "{e}");
    }

    #[test]
    fn colliding_paths_are_refused_and_devices_are_not() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("log.csv");
        std::fs::write(&log, "q1\n1\n").unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink(&log, &link).unwrap();
        let new = dir.path().join("new.csv");
        let dotted = dir.path().join(".").join("new.csv");
        let err = |args: &[PathArg]| check_distinct(args).unwrap_err().to_string();
        let e = err(&[
            PathArg::Input("the log", &log),
            PathArg::Output("-o", Some(&link)),
        ]);
        assert!(
            e.contains("-o") && e.contains("would overwrite the log"),
            "{e}"
        );
        let e = err(&[
            PathArg::Output("-o", Some(&new)),
            PathArg::Output("--report", Some(&dotted)),
        ]);
        assert!(e.contains("same file"), "{e}");
        let e = err(&[
            PathArg::Output("-o", None),
            PathArg::Output("--plot", Some(Path::new("-"))),
        ]);
        assert!(
            e.contains("-o and --plot") && e.contains("standard output"),
            "{e}"
        );
        let e = err(&[
            PathArg::Input("--joints", Path::new("-")),
            PathArg::Input("--tracker", Path::new("-")),
        ]);
        assert!(e.contains("standard input"), "{e}");
        let null = Path::new("/dev/null");
        check_distinct(&[
            PathArg::Input("the log", &log),
            PathArg::Input("--planes", &log),
            PathArg::Output("-o", Some(null)),
            PathArg::Output("--report", Some(null)),
            PathArg::Output("--plot", Some(&new)),
        ])
        .unwrap();
    }

    #[test]
    fn a_failed_rename_removes_the_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("out.csv");
        let mut o = Output::create(OutputTarget::File(file.clone())).unwrap();
        o.write_str("complete").unwrap();
        // The target became a non-empty directory while the output was written.
        std::fs::create_dir(&file).unwrap();
        std::fs::write(file.join("inside"), "x").unwrap();
        let e = o.commit().unwrap_err().to_string();
        assert!(e.contains("out.csv"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(registry().live.iter().all(|p| !p.starts_with(dir.path())));
    }

    #[test]
    fn a_failed_run_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("out.csv");
        {
            let mut o = Output::create(OutputTarget::File(file.clone())).unwrap();
            o.write_str("partial").unwrap();
        }
        assert!(!file.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
