//! The store's write protocol, for every ingest (MCAP and ASTERIX alike):
//! the lock, the cleanup of what an interrupted ingest left, the check
//! that every listed part is there, the scratch folder, and the commit
//! (staged parts renamed into place, then sensors.json, then the manifest
//! as the commit point). Until `commit`, a dropped writer leaves the
//! store as it found it. Knows nothing about decoding or validation.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::layout;
use super::manifest::Manifest;
use super::parts::PendingFile;
use super::StoreError;
use crate::model::Sensor;
use crate::util::{LockError, PidLock};

/// An open store, locked for one ingest.
pub struct StoreWriter {
    root: PathBuf,
    _lock: PidLock,
    manifest: Manifest,
    existed: bool,
    scratch: PathBuf,
    staged: Vec<PendingFile>,
    committed: bool,
}

impl StoreWriter {
    /// Creates the store folder if needed, takes its lock, loads the
    /// manifest, removes an interrupted ingest's debris and refuses a store
    /// whose manifest lists a part that is gone.
    pub fn open(root: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(root).map_err(|e| StoreError::io(root, e))?;
        let lock = PidLock::acquire(&root.join(layout::LOCK)).map_err(|e| match e {
            LockError::Held { path, pid } => StoreError::Locked { path, pid },
            LockError::Io { path, source } => StoreError::io(path, source),
        })?;
        let (manifest, existed) = match Manifest::load(root)? {
            Some((m, _)) => (m, true),
            None => (Manifest::default(), false),
        };
        clean_debris(root, &manifest)?;
        // A part the manifest lists but the folder lacks would be "already
        // in store" for ever: refused, never silently left out.
        if let Some(p) = manifest
            .parts
            .iter()
            .find(|p| !layout::resolve(root, &p.path).is_file())
        {
            return Err(StoreError::format(
                layout::resolve(root, &p.path),
                "a part the store's manifest lists is missing: the store is damaged; ingest into a new store",
            ));
        }
        let scratch = root.join(format!("{}{}", layout::SCRATCH_PREFIX, std::process::id()));
        Ok(StoreWriter {
            root: root.to_path_buf(),
            _lock: lock,
            manifest,
            existed,
            scratch,
            staged: Vec::new(),
            committed: false,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The committed manifest (the store as it was opened).
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Whether the store had a manifest when opened.
    pub fn existed(&self) -> bool {
        self.existed
    }

    /// This ingest's scratch folder, created on first use; removed when
    /// the writer is dropped.
    pub fn scratch(&self) -> Result<&Path, StoreError> {
        std::fs::create_dir_all(&self.scratch).map_err(|e| StoreError::io(&self.scratch, e))?;
        Ok(&self.scratch)
    }

    /// A part (or quarantine file) written under its temporary name, to be
    /// renamed into place by `commit` or removed if the ingest fails.
    pub fn stage(&mut self, file: PendingFile) {
        self.staged.push(file);
    }

    /// Commits: the staged files renamed into place, then `manifest`'s
    /// sensors as sensors.json, then `manifest` itself, each atomically.
    pub fn commit(mut self, manifest: &Manifest) -> Result<(), StoreError> {
        for p in &self.staged {
            p.commit()?;
        }
        self.committed = true;
        write_sensors(&self.root, &manifest.sensors)?;
        let mp = self.root.join(layout::MANIFEST);
        crate::util::write_atomic(&mp, &manifest.to_bytes()).map_err(|e| StoreError::io(&mp, e))
    }
}

impl Drop for StoreWriter {
    fn drop(&mut self) {
        if !self.committed {
            for p in &self.staged {
                p.discard();
            }
        }
        let _ = std::fs::remove_dir_all(&self.scratch);
    }
}

fn write_sensors(root: &Path, sensors: &[Sensor]) -> Result<(), StoreError> {
    let sp = root.join(layout::SENSORS);
    let mut sj = serde_json::to_vec_pretty(sensors).map_err(|source| StoreError::Json {
        path: sp.clone(),
        source,
    })?;
    sj.push(b'\n');
    crate::util::write_atomic(&sp, &sj).map_err(|e| StoreError::io(&sp, e))
}

/// Removes what an interrupted ingest left behind: part files under
/// plots/ and quarantine/ that the manifest does not list, temp files,
/// scratch folders. Only entries radalign itself names are touched: a
/// symbolic link is never followed nor removed, and a folder or file of
/// another name is left where it is.
fn clean_debris(store: &Path, m: &Manifest) -> Result<(), StoreError> {
    let listed: BTreeSet<PathBuf> = m
        .parts
        .iter()
        .map(|p| layout::resolve(store, &p.path))
        .chain(m.quarantine.iter().map(|q| layout::resolve(store, &q.path)))
        .collect();
    // `depth`: levels of partition folders still expected above the parts.
    fn walk(dir: &Path, depth: usize, listed: &BTreeSet<PathBuf>) -> Result<(), StoreError> {
        match std::fs::symlink_metadata(dir) {
            Ok(md) if md.is_dir() => {}
            Ok(_) => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(StoreError::io(dir, e)),
        }
        for e in std::fs::read_dir(dir).map_err(|e| StoreError::io(dir, e))? {
            let e = e.map_err(|e| StoreError::io(dir, e))?;
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            let ft = e.file_type().map_err(|e| StoreError::io(&p, e))?;
            if depth > 0 {
                let level = 2 - depth;
                if ft.is_dir() && layout::is_partition_dir_name(&name, level) {
                    walk(&p, depth - 1, listed)?;
                }
            } else if ft.is_file() && layout::is_part_file_name(&name) && !listed.contains(&p) {
                std::fs::remove_file(&p).map_err(|e| StoreError::io(&p, e))?;
            }
        }
        Ok(())
    }
    walk(&store.join(layout::PLOTS_DIR), 2, &listed)?;
    walk(&store.join(layout::QUARANTINE_DIR), 0, &listed)?;
    for e in std::fs::read_dir(store).map_err(|e| StoreError::io(store, e))? {
        let e = e.map_err(|e| StoreError::io(store, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let p = e.path();
        let Ok(ft) = e.file_type() else { continue };
        let own = layout::is_store_top_entry(&name);
        if own && ft.is_dir() && name.starts_with(layout::SCRATCH_PREFIX) {
            let _ = std::fs::remove_dir_all(&p);
        } else if own && ft.is_file() && name.ends_with(".tmp") {
            let _ = std::fs::remove_file(&p);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn staged(root: &Path, name: &str) -> PendingFile {
        let path = root.join(layout::QUARANTINE_DIR).join(name);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        let tmp = path.with_extension("parquet.tmp");
        std::fs::write(&tmp, b"part").unwrap();
        PendingFile { tmp, path }
    }

    #[test]
    fn a_dropped_writer_leaves_the_store_as_it_found_it() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = StoreWriter::open(dir.path()).unwrap();
        assert!(!w.existed());
        let scratch = w.scratch().unwrap().to_path_buf();
        assert!(scratch.is_dir());
        // A second ingest is refused while the lock is held.
        match StoreWriter::open(dir.path()) {
            Err(StoreError::Locked { .. }) => {}
            other => panic!("expected Locked, got {:?}", other.err()),
        }
        let p = staged(dir.path(), "part-00000.parquet");
        let tmp = p.tmp.clone();
        w.stage(p);
        drop(w);
        assert!(!tmp.exists() && !scratch.exists());
        assert!(!dir.path().join(layout::MANIFEST).exists());
        // The lock went with it.
        StoreWriter::open(dir.path()).unwrap();
    }

    #[test]
    fn commit_renames_the_staged_files_then_writes_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = StoreWriter::open(dir.path()).unwrap();
        let p = staged(dir.path(), "part-00000.parquet");
        let path = p.path.clone();
        w.stage(p);
        let mut m = w.manifest().clone();
        m.quarantine.push(crate::store::QuarantineEntry {
            path: "quarantine/part-00000.parquet".into(),
            rows: 1,
        });
        w.commit(&m).unwrap();
        assert!(path.is_file());
        assert!(dir.path().join(layout::SENSORS).is_file());
        let w = StoreWriter::open(dir.path()).unwrap();
        assert!(w.existed());
        assert_eq!(w.manifest().quarantine.len(), 1);
        // Listed: not debris.
        assert!(path.is_file());
    }

    #[test]
    fn a_listed_part_that_is_gone_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let w = StoreWriter::open(dir.path()).unwrap();
        let mut m = w.manifest().clone();
        m.parts.push(crate::store::PartEntry {
            path: "plots/date=2026-01-15/sensor=R1/part-00000.parquet".into(),
            date: "2026-01-15".into(),
            sensor: "R1".into(),
            rows: 1,
            min_time_ns: 0,
            max_time_ns: 0,
            sha256: None,
        });
        w.commit(&m).unwrap();
        let e = StoreWriter::open(dir.path()).err().unwrap();
        assert!(e.to_string().contains("is missing"), "{e}");
    }
}
