//! Persistent storage in the data directory: one folder per run (`runs/<id>/run.json` with
//! its metadata and result, plus its CSV files) and identified parameter files
//! (`params/<id>.json`). Files are written to a temporary name and renamed, so a crash never
//! leaves half a run.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use identify::params::ParamFile;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::jobs::{JobKind, JobStatus};

/// A storage failure, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A stored JSON file is not what it should be.
    #[error("{path}: not a thrustlab run file: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The error.
        source: serde_json::Error,
    },
    /// A stored parameter file is unreadable.
    #[error(transparent)]
    Params(#[from] identify::params::ParamsError),
}

/// The metadata of a stored run (the items of `GET /api/runs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct RunMeta {
    /// Run id (the id of the job that made it).
    pub id: String,
    /// What made it.
    pub kind: JobKind,
    /// Creation time, RFC 3339 UTC.
    pub created: String,
    /// Human label.
    pub label: String,
    /// Propeller, for sweeps and speed tests.
    pub prop: Option<String>,
    /// Final job status (`done`, `failed`, `cancelled`).
    pub status: JobStatus,
    /// Names of the downloadable files (`GET /api/runs/{id}/files/{name}`).
    pub files: Vec<String>,
}

#[derive(Serialize, Deserialize)]
struct RunFile {
    meta: RunMeta,
    result: Value,
}

/// The data directory.
#[derive(Debug, Clone)]
pub struct Storage {
    root: PathBuf,
}

/// Whether `id` is safe as a file name (letters, digits, `-`, `_`, `.` not leading).
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 128
        && !id.starts_with('.')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// Whether `name` is safe as the name of a run file: one or two [`valid_id`] parts joined
/// by `/` (a sweep's rig files are in a folder: `rig/raw.csv`). Refuses `..`, absolute
/// paths, backslashes and empty parts.
pub fn valid_file_name(name: &str) -> bool {
    let parts: Vec<&str> = name.split('/').collect();
    parts.len() <= 2 && parts.iter().all(|p| valid_id(p))
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StorageError + '_ {
    move |source| StorageError::Io {
        path: path.to_owned(),
        source,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StorageError> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

impl Storage {
    /// Opens (creating) the data directory `root`, and stores the sweeps an earlier process
    /// left unfinished (see [`Storage::recover_interrupted`]).
    pub fn open(root: impl Into<PathBuf>) -> Result<Self, StorageError> {
        let root = root.into();
        for sub in ["runs", "params"] {
            let p = root.join(sub);
            std::fs::create_dir_all(&p).map_err(io(&p))?;
        }
        let s = Self { root };
        s.recover_interrupted()?;
        Ok(s)
    }

    /// A sweep writes its rig files as it goes and its `run.json` only at the end: a run
    /// folder with `rig/run.json` and no `run.json` is a sweep whose process stopped while it
    /// ran. Stores it (status `failed`, its summarised steps, its files) so that it is listed,
    /// downloadable and deletable; returns the ids. Call it only when no sweep is running.
    /// A folder that cannot be read is skipped (and reported on stderr).
    pub fn recover_interrupted(&self) -> Result<Vec<String>, StorageError> {
        let dir = self.root.join("runs");
        let mut out = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let entry = entry.map_err(io(&dir))?;
            let id = entry.file_name().to_string_lossy().into_owned();
            let Some(run) = self.run_dir(&id) else {
                continue;
            };
            let rig = run.join("rig");
            if run.join("run.json").exists() || !rig.join("run.json").is_file() {
                continue;
            }
            match crate::sweep::interrupted_run(&id, &rig) {
                Ok((meta, result, steps)) => {
                    let result = serde_json::to_value(&result).unwrap_or(Value::Null);
                    match self.save_run(&meta, &result, &[("steps.csv".to_owned(), steps)]) {
                        Ok(()) => out.push(id),
                        Err(e) => eprintln!("thrustlab: interrupted run {id} not stored: {e}"),
                    }
                }
                Err(e) => eprintln!("thrustlab: interrupted run {id} not recovered: {e}"),
            }
        }
        Ok(out)
    }

    /// The data directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn run_dir(&self, id: &str) -> Option<PathBuf> {
        valid_id(id).then(|| self.root.join("runs").join(id))
    }

    /// Stores a run: its metadata, result and files (`name`, bytes). Replaces an older one.
    pub fn save_run(
        &self,
        meta: &RunMeta,
        result: &Value,
        files: &[(String, Vec<u8>)],
    ) -> Result<(), StorageError> {
        let dir = self.run_dir(&meta.id).ok_or_else(|| StorageError::Io {
            path: PathBuf::from(&meta.id),
            source: std::io::Error::other("invalid run id"),
        })?;
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        for (name, bytes) in files {
            if valid_id(name) && name != "run.json" {
                write_atomic(&dir.join(name), bytes)?;
            }
        }
        let file = RunFile {
            meta: meta.clone(),
            result: result.clone(),
        };
        let path = dir.join("run.json");
        let bytes = serde_json::to_vec_pretty(&file).map_err(|source| StorageError::Json {
            path: path.clone(),
            source,
        })?;
        write_atomic(&path, &bytes)
    }

    /// All stored runs, newest first. Unreadable entries are skipped (and reported on stderr)
    /// so that one damaged folder does not hide the others.
    pub fn list_runs(&self) -> Result<Vec<RunMeta>, StorageError> {
        let dir = self.root.join("runs");
        let mut out = Vec::new();
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let entry = entry.map_err(io(&dir))?;
            let id = entry.file_name().to_string_lossy().into_owned();
            match self.load_run(&id) {
                Ok(Some((meta, _))) => out.push(meta),
                Ok(None) => {}
                Err(e) => eprintln!("thrustlab: skipping run: {e}"),
            }
        }
        out.sort_by(|a, b| b.created.cmp(&a.created).then(b.id.cmp(&a.id)));
        Ok(out)
    }

    /// One run's metadata and result, `None` if there is no such run.
    pub fn load_run(&self, id: &str) -> Result<Option<(RunMeta, Value)>, StorageError> {
        let Some(dir) = self.run_dir(id) else {
            return Ok(None);
        };
        let path = dir.join("run.json");
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(&path)(e)),
        };
        let f: RunFile =
            serde_json::from_slice(&bytes).map_err(|source| StorageError::Json { path, source })?;
        Ok(Some((f.meta, f.result)))
    }

    /// The bytes of file `name` of run `id`, if both exist and the file is listed
    /// (`name` may name a file in a folder of the run, e.g. `rig/raw.csv`).
    pub fn run_file(&self, id: &str, name: &str) -> Result<Option<Vec<u8>>, StorageError> {
        let Some((meta, result)) = self.load_run(id)? else {
            return Ok(None);
        };
        if name == "run.json" {
            let v = serde_json::json!({"meta": meta, "result": result});
            return Ok(serde_json::to_vec_pretty(&v).ok());
        }
        if !meta.files.iter().any(|f| f == name) || !valid_file_name(name) {
            return Ok(None);
        }
        let Some(dir) = self.run_dir(id) else {
            return Ok(None);
        };
        let path = name.split('/').fold(dir, |p, part| p.join(part));
        match std::fs::read(&path) {
            Ok(b) => Ok(Some(b)),
            // Listed but gone (e.g. removed by hand): no such file.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io(&path)(e)),
        }
    }

    /// Whether run `id` has a folder with a `run.json` (readable or not).
    pub fn run_exists(&self, id: &str) -> bool {
        self.run_dir(id)
            .is_some_and(|d| d.join("run.json").exists())
    }

    /// Removes whatever run `id` has written (a deleted job's files), if anything.
    pub fn remove_run_dir(&self, id: &str) -> Result<(), StorageError> {
        let Some(dir) = self.run_dir(id) else {
            return Ok(());
        };
        match std::fs::remove_dir_all(&dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(&dir)(e)),
            _ => Ok(()),
        }
    }

    /// Deletes run `id` with everything in its folder (also the rig files of a sweep);
    /// false if there was none.
    pub fn delete_run(&self, id: &str) -> Result<bool, StorageError> {
        let Some(dir) = self.run_dir(id) else {
            return Ok(false);
        };
        if !dir.join("run.json").exists() {
            return Ok(false);
        }
        std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
        Ok(true)
    }

    /// Stores parameter file `file` as `params/<id>.json`.
    pub fn save_params(&self, file: &ParamFile) -> Result<(), StorageError> {
        let path = self.root.join("params").join(format!("{}.json", file.id));
        write_atomic(&path, file.to_json().as_bytes())
    }

    /// The newest stored parameter file (by its `created` time, then id), if any; a file
    /// that cannot be read is skipped (and reported on stderr).
    pub fn latest_params(&self) -> Result<Option<ParamFile>, StorageError> {
        let dir = self.root.join("params");
        let mut newest: Option<(String, String, ParamFile)> = None;
        for entry in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let entry = entry.map_err(io(&dir))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(id) = name.strip_suffix(".json") else {
                continue;
            };
            match self.load_params(id) {
                Ok(Some(v)) => {
                    let created = v.created.clone();
                    let key = (created, id.to_owned());
                    if newest
                        .as_ref()
                        .is_none_or(|(c, i, _)| key > (c.clone(), i.clone()))
                    {
                        newest = Some((key.0, key.1, v));
                    }
                }
                Ok(None) => {}
                Err(e) => eprintln!("thrustlab: skipping parameter file: {e}"),
            }
        }
        Ok(newest.map(|(_, _, v)| v))
    }

    /// Parameter file `id`, if any. Errors name the file relative to the data directory.
    pub fn load_params(&self, id: &str) -> Result<Option<ParamFile>, StorageError> {
        if !valid_id(id) {
            return Ok(None);
        }
        let path = self.root.join("params").join(format!("{id}.json"));
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let shown = std::path::PathBuf::from(format!("params/{id}.json"));
                Ok(Some(ParamFile::from_json(&text, &shown)?))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io(&path)(e)),
        }
    }
}

/// Now as RFC 3339 UTC with seconds, e.g. `2026-12-14T20:22:43Z`.
pub fn rfc3339_now() -> String {
    stand_driver::runfile::rfc3339_utc_seconds(SystemTime::now())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Job ids and `created` stamps rely on the whole-second form `YYYY-MM-DDTHH:MM:SSZ`.
    #[test]
    fn now_is_rfc3339_to_the_second() {
        let now = rfc3339_now();
        assert_eq!(now.len(), 20, "{now}");
        assert!(now.ends_with('Z') && now.as_bytes()[10] == b'T', "{now}");
        assert!(now.starts_with("20"), "{now}");
    }

    #[test]
    fn ids_cannot_escape_the_data_directory() {
        assert!(valid_id("sweep-20261214T202243-ab12"));
        assert!(valid_id("steps.csv"));
        assert!(!valid_id("../etc"));
        assert!(!valid_id("a/b"));
        assert!(!valid_id(".hidden"));
        assert!(!valid_id(""));
        assert!(valid_file_name("rig/raw.csv"));
        assert!(valid_file_name("steps.csv"));
        for bad in [
            "rig/../run.json",
            "../rig/raw.csv",
            "..",
            "/etc/passwd",
            "rig//raw.csv",
            "rig/",
            "rig\\raw.csv",
            "..\\run.json",
            "a/b/c.csv",
            "rig/%2e%2e",
            "C:raw.csv",
        ] {
            assert!(!valid_file_name(bad), "{bad}");
        }
    }

    #[test]
    fn the_latest_parameter_file_is_the_newest() {
        let dir = tempfile::tempdir().expect("tempdir");
        let s = Storage::open(dir.path()).expect("open");
        assert_eq!(s.latest_params().expect("none"), None);
        let file = |id: &str, created: &str| {
            let prop = identify::propeller::Propeller::preset("15x8").expect("preset");
            let mut f = ParamFile::new(id.into(), created.into(), "test".into());
            f.insert(identify::params::PropellerParams::new(
                prop.clone(),
                identify::params::exact(prop.k_t),
                None,
                None,
                vec![],
            ));
            f
        };
        let old = file("params-b", "2026-12-14T20:00:00Z");
        let new = file("params-a", "2026-12-14T21:00:00Z");
        s.save_params(&old).expect("save");
        s.save_params(&new).expect("save");
        std::fs::write(dir.path().join("params").join("broken.json"), "{").expect("write");
        assert_eq!(
            s.latest_params().expect("latest").map(|f| f.id),
            Some(new.id)
        );
    }

    #[test]
    fn a_run_round_trips_and_is_deleted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let s = Storage::open(dir.path()).expect("open");
        let meta = RunMeta {
            id: "r1".into(),
            kind: crate::jobs::JobKind::Sweep,
            created: rfc3339_now(),
            label: "test".into(),
            prop: Some("15x8".into()),
            status: crate::jobs::JobStatus::Done,
            files: vec!["steps.csv".into()],
        };
        let result = serde_json::json!({"steps": []});
        s.save_run(&meta, &result, &[("steps.csv".into(), b"duty\n".to_vec())])
            .expect("save");
        assert_eq!(s.list_runs().expect("list"), vec![meta.clone()]);
        assert_eq!(
            s.load_run("r1").expect("load"),
            Some((meta.clone(), result.clone()))
        );
        assert_eq!(
            s.run_file("r1", "steps.csv").expect("file"),
            Some(b"duty\n".to_vec())
        );
        assert_eq!(s.run_file("r1", "other.csv").expect("file"), None);
        // Files in a folder of the run, when listed.
        let rig = dir.path().join("runs").join("r1").join("rig");
        std::fs::create_dir_all(&rig).expect("mkdir");
        std::fs::write(rig.join("raw.csv"), b"Time (s)\n").expect("write");
        assert_eq!(
            s.run_file("r1", "rig/raw.csv").expect("file"),
            None,
            "not listed"
        );
        let listed = RunMeta {
            files: vec![
                "steps.csv".into(),
                "rig/raw.csv".into(),
                "rig/gone.csv".into(),
            ],
            ..meta.clone()
        };
        s.save_run(&listed, &result, &[]).expect("save");
        assert_eq!(
            s.run_file("r1", "rig/raw.csv").expect("file"),
            Some(b"Time (s)\n".to_vec())
        );
        assert_eq!(s.run_file("r1", "rig/gone.csv").expect("file"), None);
        s.save_run(&meta, &result, &[]).expect("save");
        assert!(s.delete_run("r1").expect("delete"));
        assert!(!rig.exists(), "the rig folder goes with the run");
        assert!(!s.delete_run("r1").expect("delete"));
        assert!(s.list_runs().expect("list").is_empty());
    }
}
