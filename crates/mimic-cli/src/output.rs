//! Files the CLI writes: atomic writes, no overwriting without `--force`, run folders.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

/// Refuse to replace an existing path unless `force`.
pub fn check_fresh(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        bail!("{} already exists; pass --force to overwrite it", path.display());
    }
    Ok(())
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, then a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let mut f = fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    f.write_all(bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    f.sync_all().ok();
    drop(f);
    fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// The lock file of a run folder: a process that writes the folder holds an exclusive lock on it
/// (`std::fs::File::try_lock`) for as long as it runs, so a second writer of the same `--out`
/// fails at once instead of mixing its files with the first one's. The operating system drops
/// the lock when the process ends, however it ends (a kill -9 included), so a stale file never
/// blocks a later run.
pub const LOCK_FILE: &str = ".mimic.lock";

/// Names a run folder of mimic may hold, which `--force` deletes: the files every run writes
/// (`run.toml`, `config.toml`, metrics, curves, weights, checkpoints, policies, DAgger's round
/// files, an experiment's `results.md`, the racing camera run's `lap.gif`), the lock file and the temporary files of interrupted atomic writes. Anything else in
/// the folder (a subfolder, a user's notes) makes `--force` refuse rather than delete it.
fn is_run_file(name: &str) -> bool {
    const EXTS: [&str; 8] = [".toml", ".csv", ".png", ".svg", ".gif", ".safetensors", ".json", ".md"];
    name == LOCK_FILE
        || (name.starts_with('.') && (name.contains(".tmp-") || name.ends_with(".tmp")))
        || (!name.starts_with('.') && EXTS.iter().any(|e| name.ends_with(e)))
        || (name.ends_with(".tmp") && EXTS.iter().any(|e| name.trim_end_matches(".tmp").ends_with(e)))
}

/// Exit the process as a kill would, for tests of `--resume`: when the environment variable
/// `MIMIC_TEST_EXIT_AFTER` is `N` and `count == N`, exit at once with status 137 (what a shell
/// reports for kill -9), without writing anything more. Trainers call it after each checkpoint
/// (DQN) or round (DAgger) has been saved. Hidden, test-only: no flag names it.
pub fn test_exit_point(count: u64) {
    if let Some(n) = std::env::var_os("MIMIC_TEST_EXIT_AFTER").and_then(|v| v.to_str()?.parse::<u64>().ok()) {
        if n == count {
            std::process::exit(137);
        }
    }
}

/// A run folder: `--out DIR`, created fresh (or emptied with `--force`), locked for the life of
/// the value ([`LOCK_FILE`]).
pub struct RunDir {
    root: PathBuf,
    /// The open lock file; the lock is held until the `RunDir` is dropped (or the process ends).
    _lock: Option<fs::File>,
}

/// Take the exclusive lock of run folder `root` (which exists), or fail naming the other writer.
fn lock(root: &Path) -> Result<fs::File> {
    let p = root.join(LOCK_FILE);
    let f = fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&p)
        .with_context(|| format!("cannot create the lock file {}", p.display()))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(fs::TryLockError::WouldBlock) => bail!(
            "run folder {} is being written by another mimic process (it holds {}); wait for it to end or \
             choose another --out",
            root.display(),
            p.display()
        ),
        Err(fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("cannot lock {}", p.display())),
    }
}

/// The entries of folder `root` but its lock file: (name, path).
fn entries(root: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut names = Vec::new();
    for entry in fs::read_dir(root).with_context(|| format!("{} is not a readable folder", root.display()))? {
        let entry = entry.with_context(|| format!("cannot list {}", root.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name != LOCK_FILE {
            names.push((name, entry.path()));
        }
    }
    Ok(names)
}

/// Whether the folder `root` holding `names` may become a new run folder: empty, or (with
/// `force`) a mimic run folder holding only files that runs write.
fn check_replaceable(root: &Path, names: &[(String, PathBuf)], force: bool) -> Result<()> {
    if names.is_empty() {
        return Ok(());
    }
    if !force {
        bail!("run folder {} already exists and is not empty; pass --force to overwrite it", root.display());
    }
    // A mimic run folder: run.toml (every run), results.md (experiments) or the lock file of an
    // earlier run.
    let is_run = ["run.toml", "results.md", LOCK_FILE].iter().any(|n| root.join(n).is_file());
    let mut foreign: Vec<&str> =
        names.iter().filter(|(n, p)| !p.is_file() || !is_run_file(n)).map(|(n, _)| n.as_str()).collect();
    foreign.sort();
    if is_run && foreign.is_empty() {
        return Ok(());
    }
    let what = if is_run {
        format!("it also holds {} that a mimic run does not write", foreign.join(", "))
    } else {
        "it has no run.toml, so it is not a mimic run folder".to_string()
    };
    bail!(
        "--force replaces mimic run folders only, and {} is not one that can be emptied safely: {what}; \
         nothing was deleted (choose another --out, or move those files away)",
        root.display()
    )
}

impl RunDir {
    /// Create `root` and lock it. An existing folder must be empty (a lock file aside); with
    /// `force`, an existing mimic run folder (one with `run.toml`, holding only the files runs
    /// write, see [`is_run_file`]) is emptied first, so that nothing of the older run survives
    /// into the new one. A non-empty folder that is not a run folder is refused even with `force`:
    /// its files are not ours to delete.
    pub fn create(root: &Path, force: bool) -> Result<Self> {
        if root.exists() && !root.is_dir() {
            bail!("--out {} exists and is not a folder", root.display());
        }
        // Check before creating anything (not even the lock file goes into a folder we refuse),
        // then again under the lock, which is what counts.
        if root.exists() {
            let names = entries(root)?;
            if !names.is_empty() && root.join(LOCK_FILE).is_file() {
                drop(lock(root)?); // fails if another process holds it
            }
            check_replaceable(root, &names, force)?;
        }
        fs::create_dir_all(root).with_context(|| format!("cannot create run folder {}", root.display()))?;
        let lock = lock(root)?;
        let names = entries(root)?;
        check_replaceable(root, &names, force)?;
        for (_, p) in &names {
            fs::remove_file(p).with_context(|| format!("--force: cannot delete {}", p.display()))?;
        }
        Ok(Self { root: root.to_path_buf(), _lock: Some(lock) })
    }
    /// Open an existing run folder to read it (`eval`); no lock.
    pub fn open(root: &Path) -> Result<Self> {
        if !root.is_dir() {
            bail!("run folder {} does not exist", root.display());
        }
        Ok(Self { root: root.to_path_buf(), _lock: None })
    }
    /// Open an existing run folder to write it (`--resume`), holding its lock.
    pub fn open_locked(root: &Path) -> Result<Self> {
        let mut run = Self::open(root)?;
        run._lock = Some(lock(root)?);
        Ok(run)
    }
    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }
    /// Write a file inside the folder atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<PathBuf> {
        let p = self.path(name);
        write_atomic(&p, bytes)?;
        Ok(p)
    }
    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// Write `value` as TOML (e.g. the resolved config) atomically.
    pub fn write_toml<T: serde::Serialize>(&self, name: &str, value: &T) -> Result<PathBuf> {
        let text = toml::to_string_pretty(value).with_context(|| format!("cannot encode {name} as TOML"))?;
        self.write(name, text.as_bytes())
    }
    /// Read a TOML file of the folder, naming the file on errors.
    pub fn read_toml<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<T> {
        let p = self.path(name);
        let text = fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
        toml::from_str(&text).with_context(|| format!("{} is not a valid {name}", p.display()))
    }
    /// The run's header (`run.toml`): which command made it, so `mimic eval --run` knows how to load it.
    pub fn write_info(&self, info: &RunInfo) -> Result<PathBuf> {
        self.write_toml("run.toml", info)
    }
    /// Read `run.toml`.
    pub fn info(&self) -> Result<RunInfo> {
        self.read_toml("run.toml")
    }
}

/// `run.toml` in every run folder: what made it.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// The algorithm (`dqn`, `fqi`, `online-q`, `sarsa`, `q-learning`, `expected-sarsa`, `bc`, `dagger`).
    pub algo: String,
    /// Environment id.
    pub env: String,
    /// The env's kwargs (`--env-kwargs`, e.g. `track=circuit,speed=6`), so that `mimic eval RUN`
    /// rebuilds the same env; absent for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_kwargs: Option<String>,
    /// The run's seed.
    pub seed: u64,
    /// mimic version that wrote it.
    pub mimic_version: String,
    /// The command line that made it.
    pub command: String,
    /// The expert of an imitation run (`dagger`, `demo`), as given, e.g. `search:8`; absent for
    /// runs without one. `--resume` refuses another expert.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expert: Option<String>,
    /// DQN runs: the final evaluation's episodes (`--eval-episodes`), which `--resume` keeps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_episodes: Option<usize>,
    /// DQN runs: env steps between checkpoints (`--checkpoint-every`), which `--resume` keeps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<u64>,
    /// The command lines that resumed the run (`--resume`), oldest first; empty for a run that
    /// ran in one go. With `command`, what actually ran.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resumed: Vec<String>,
}

impl RunInfo {
    /// A header for this process's command line.
    pub fn new(algo: &str, env: &str, seed: u64) -> Self {
        Self {
            algo: algo.to_string(),
            env: env.to_string(),
            env_kwargs: None,
            seed,
            mimic_version: env!("CARGO_PKG_VERSION").to_string(),
            command: command_line(),
            expert: None,
            eval_episodes: None,
            checkpoint_every: None,
            resumed: Vec::new(),
        }
    }
    /// The same header recording `--env-kwargs` (empty: none).
    pub fn with_env_kwargs(mut self, kwargs: &str) -> Self {
        self.env_kwargs = crate::cmd::recorded_kwargs(kwargs);
        self
    }
    /// Record that this process's command line resumed the run.
    pub fn push_resume(&mut self) {
        self.resumed.push(command_line());
    }
}

/// This process's command line, space-separated.
fn command_line() -> String {
    std::env::args().collect::<Vec<_>>().join(" ")
}

/// A CSV table built in memory and written atomically.
pub struct Csv {
    out: String,
    cols: usize,
}

impl Csv {
    /// Start a table with a header row.
    pub fn new(header: &[&str]) -> Self {
        Self { out: format!("{}\n", header.join(",")), cols: header.len() }
    }
    /// Append a row (must have as many fields as the header).
    pub fn row(&mut self, fields: &[String]) {
        debug_assert_eq!(fields.len(), self.cols);
        self.out.push_str(&fields.join(","));
        self.out.push('\n');
    }
    /// The text.
    pub fn as_str(&self) -> &str {
        &self.out
    }
}

/// Mean and population standard deviation.
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_and_no_overwrite_without_force() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_atomic(&p, b"one").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"one");
        let err = check_fresh(&p, false).unwrap_err().to_string();
        assert!(err.contains("already exists") && err.contains("--force"), "{err}");
        check_fresh(&p, true).unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        // No temporary files are left behind.
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn run_dir_refuses_a_non_empty_folder_without_force() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunDir::create(&dir.path().join("r"), false).unwrap();
        run.write_info(&RunInfo::new("bc", "CartPole-v1", 0)).unwrap();
        drop(run);
        assert!(RunDir::create(&dir.path().join("r"), false).is_err());
        assert!(RunDir::create(&dir.path().join("r"), true).is_ok());
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn force_empties_a_run_folder_and_refuses_other_folders() {
        let dir = tempfile::tempdir().unwrap();
        let r = dir.path().join("r");
        let run = RunDir::create(&r, false).unwrap();
        run.write_info(&RunInfo::new("dqn", "CartPole-v1", 0)).unwrap();
        // lap.gif: the racing camera run's animation (`--force` on that run's own folder once
        // refused it as a file runs do not write).
        for f in [
            "best.safetensors",
            "eval.csv",
            "round-001.json",
            "curve.png",
            "lap.gif",
            ".x.tmp-9",
            "state.json.tmp",
        ] {
            run.write(f, b"old").unwrap();
        }
        drop(run);
        // Nothing of the old run survives --force.
        let run = RunDir::create(&r, true).unwrap();
        assert_eq!(names(&r), [LOCK_FILE]);
        drop(run);
        // A run folder with a file that runs do not write: refused, nothing deleted.
        fs::write(r.join("run.toml"), "x").unwrap();
        fs::write(r.join("notes.txt"), "mine").unwrap();
        let e = format!("{:#}", RunDir::create(&r, true).err().unwrap());
        assert!(e.contains("notes.txt") && e.contains("nothing was deleted"), "{e}");
        assert_eq!(names(&r), [LOCK_FILE, "notes.txt", "run.toml"]);
        fs::remove_file(r.join("notes.txt")).unwrap();
        // A folder that is not a run folder: refused even with --force.
        let u = dir.path().join("u");
        fs::create_dir(&u).unwrap();
        fs::write(u.join("data.csv"), "1").unwrap();
        let e = format!("{:#}", RunDir::create(&u, true).err().unwrap());
        assert!(e.contains("not a mimic run folder"), "{e}");
        assert_eq!(names(&u), ["data.csv"]);
    }

    #[test]
    fn a_second_writer_is_refused_while_the_first_holds_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let r = dir.path().join("r");
        let first = RunDir::create(&r, false).unwrap();
        let e = format!("{:#}", RunDir::create(&r, true).err().unwrap());
        assert!(e.contains("another mimic process"), "{e}");
        assert!(RunDir::open_locked(&r).is_err());
        drop(first);
        assert!(RunDir::open_locked(&r).is_ok());
    }

    #[test]
    fn mean_std_is_population() {
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
    }
}
