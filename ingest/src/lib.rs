//! Ingest: the public You2Me release (both captures, exactly as shipped), raw unsynchronised
//! recordings ([`raw`]) and ROS 2 bags ([`rosbag`]) into one MCAP file per sequence plus
//! `manifest.json`, with a pluggable scene feature ([`scene`]).
//!
//! Data flows one way: release folders -> [`release::ingest_sequence`] ->
//! `DATA/<capture>/<seq>.mcap`.
//! Nothing here knows about methods or metrics. Every input is read through the bounded,
//! tolerant readers of [`text`]; every output is written under a temporary name and renamed.
//!
//! It must never depend on a method crate, `eval` or `reports`.

mod clock;
pub mod error;
pub mod gradients;
mod hdpose;
pub mod homography;
pub mod jpeg;
pub mod level;
pub mod numbered;
pub mod openpose;
pub mod panoptic;
pub mod raw;
pub mod release;
pub mod rosbag;
pub mod scene;
mod spilled;
pub mod text;

pub use error::{IngestError, Result};
use rayon::prelude::*;
use release::{SequenceDir, SequenceOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use you2me_core::manifest::{hex, Failure, Manifest, ManifestEntry};
use you2me_core::sequence::{output_sequence_name, validate_sequence_name};
use you2me_core::Capture;

/// Options of `you2me-bench ingest`.
#[derive(Debug, Clone, Default)]
pub struct IngestOptions {
    /// Panoptic sequence -> wearer body id.
    pub wearer_map: BTreeMap<String, i64>,
    /// Worker threads (0 = all cores).
    pub jobs: usize,
    /// Ingest the good sequences and list the failed ones instead of stopping.
    pub keep_going: bool,
    /// Process only the K-th of N parts (0-based K).
    pub shard: Option<(usize, usize)>,
    /// Do not pass JPEG frames into the MCAP.
    pub no_images: bool,
    /// Compute homographies from the frames instead of reading the shipped files.
    pub recompute_homography: bool,
    /// Ingest the raw, unsynchronised recordings (`<seq>/unprocessed/`) instead of the
    /// synchronised release folders.
    pub raw: bool,
    /// Alignments given by hand for raw sequences (`--offset`): per sequence, or for all.
    pub offsets: OffsetOverrides,
    /// The s_t extractor (`--scene`).
    pub scene: scene::Scene,
    /// Level each Kinect skeleton stream by its floor's estimated normal (`--level-kinect`,
    /// [`level`]).
    pub level_kinect: bool,
}

/// `--offset` values: `SEQ=SECONDS[@RATE]` for one sequence, `SECONDS[@RATE]` for all.
#[derive(Debug, Clone, Default)]
pub struct OffsetOverrides {
    pub all: Option<raw::OffsetOverride>,
    pub per_sequence: BTreeMap<String, raw::OffsetOverride>,
}

impl OffsetOverrides {
    pub fn get(&self, sequence: &str) -> Option<raw::OffsetOverride> {
        self.per_sequence.get(sequence).copied().or(self.all)
    }

    /// Parse one `--offset` value.
    pub fn add(&mut self, spec: &str) -> Result<()> {
        let bad = |m: &str| {
            IngestError::Usage(format!(
                "--offset {spec:?}: {m} (expected SECONDS, SECONDS@RATE or SEQ=SECONDS[@RATE])"
            ))
        };
        let (seq, value) = match spec.split_once('=') {
            Some((s, v)) => (Some(s.trim()), v.trim()),
            None => (None, spec.trim()),
        };
        let (off, rate) = match value.split_once('@') {
            Some((o, r)) => (o, Some(r)),
            None => (value, None),
        };
        let offset_s: f64 = off
            .trim()
            .parse()
            .map_err(|_| bad("the offset is not a number"))?;
        let rate: f64 = match rate {
            Some(r) => r
                .trim()
                .parse()
                .map_err(|_| bad("the rate is not a number"))?,
            None => 1.0,
        };
        let rate_ok = rate.is_finite() && (0.9..=1.1).contains(&rate);
        if !(offset_s.is_finite() && rate_ok) {
            return Err(bad(
                "the offset must be finite and the rate within 0.9..1.1",
            ));
        }
        let o = raw::OffsetOverride { offset_s, rate };
        match seq {
            Some(name) => {
                validate_sequence_name(name).map_err(|e| bad(&e.to_string()))?;
                self.per_sequence.insert(name.to_string(), o);
            }
            None => self.all = Some(o),
        }
        Ok(())
    }
}

/// What an ingest run did.
#[derive(Debug, Clone)]
pub struct IngestReport {
    pub manifest: Manifest,
    pub ingested: Vec<String>,
    pub skipped: Vec<String>,
}

/// Find `<root>/{kinect,cmu}/<seq>/synchronized` (also one level further down, for roots
/// that hold the tarballs' outer folders). Sorted, deterministic. Folders whose name cannot
/// be a sequence name are left out (see [`discover_with`]).
pub fn discover(root: &Path) -> Result<Vec<SequenceDir>> {
    Ok(discover_with(root, "synchronized")?.sequences)
}

/// A sequence folder whose name cannot be a file name here (see
/// `you2me_core::sequence::output_sequence_name`): it fails alone.
#[derive(Debug)]
pub struct RejectedFolder {
    pub capture: Capture,
    /// The folder's name as found (lossily decoded when it is not UTF-8).
    pub folder: String,
    pub error: IngestError,
}

/// What [`discover_with`] finds.
#[derive(Debug, Default)]
pub struct Discovered {
    pub sequences: Vec<SequenceDir>,
    pub rejected: Vec<RejectedFolder>,
}

/// Sequence folders `<root>/{kinect,cmu}/<seq>` that hold the folder `inner`, each under its
/// output name; folders whose name cannot be one are in `rejected`.
pub(crate) fn discover_with(root: &Path, inner: &str) -> Result<Discovered> {
    let meta = std::fs::metadata(root).map_err(|e| IngestError::io(root, e))?;
    if !meta.is_dir() {
        return Err(IngestError::parse(root, "release root is not a folder"));
    }
    let mut bases = vec![root.to_path_buf()];
    for e in std::fs::read_dir(root)
        .map_err(|e| IngestError::io(root, e))?
        .flatten()
    {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if name != "kinect" && name != "cmu" && p.is_dir() && !name.starts_with('.') {
            bases.push(p);
        }
    }
    let mut out = Vec::new();
    let mut rejected = Vec::new();
    for base in bases {
        for capture in Capture::ALL {
            let cap_dir = base.join(capture.release_dir());
            let Ok(entries) = std::fs::read_dir(&cap_dir) else {
                continue;
            };
            for e in entries {
                let e = e.map_err(|err| IngestError::io(&cap_dir, err))?;
                let path = e.path();
                if !path.join(inner).is_dir() {
                    continue;
                }
                let folder = e.file_name().to_string_lossy().to_string();
                let name = match output_sequence_name(&folder) {
                    Ok(name) => name.into_owned(),
                    Err(err) => {
                        // Named in the error by its escaped form, never printed raw.
                        let error = IngestError::parse(
                            cap_dir.join(folder.escape_debug().to_string()),
                            err.to_string(),
                        );
                        rejected.push(RejectedFolder {
                            capture,
                            folder,
                            error,
                        });
                        continue;
                    }
                };
                if out
                    .iter()
                    .any(|s: &SequenceDir| s.capture == capture && s.name == name)
                {
                    return Err(IngestError::parse(
                        &path,
                        "sequence found twice under the release root",
                    ));
                }
                let release_name = (name != folder).then_some(folder);
                out.push(SequenceDir {
                    capture,
                    name,
                    dir: path,
                    release_name,
                });
            }
        }
    }
    out.sort();
    rejected.sort_by(|a, b| (a.capture, &a.folder).cmp(&(b.capture, &b.folder)));
    Ok(Discovered {
        sequences: out,
        rejected,
    })
}

pub(crate) fn file_sha256(path: &Path) -> Result<String> {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    let mut f = std::fs::File::open(path).map_err(|e| IngestError::io(path, e))?;
    std::io::copy(&mut f, &mut h).map_err(|e| IngestError::io(path, e))?;
    Ok(hex(&h.finalize()))
}

/// Read a `--wearer-map` file: a JSON object `{"1-catch1": 0, ...}` (sequence -> body id).
pub fn read_wearer_map(path: &Path) -> Result<BTreeMap<String, i64>> {
    let map: BTreeMap<String, i64> = text::json(path)?;
    for k in map.keys() {
        validate_sequence_name(k).map_err(|e| IngestError::parse(path, e.to_string()))?;
    }
    Ok(map)
}

/// Ingest every sequence under `root` into `out`. `progress(done, total)` is called after
/// each sequence. Unchanged sequences (same inputs, MCAP still present) are skipped.
/// Hands the memory a finished sequence freed back to the system. glibc keeps freed memory in
/// the arena of the thread that allocated it (the frame decoders run on rayon's threads), so
/// the resident size climbed from sequence to sequence although the heap did not: 4 raw
/// recordings of 8000 frames, one after the other, peaked at 132.5 MB resident (124.0 with
/// this) with a heap peak of 65.9 MB, the same as for one of them (heaptrack).
fn release_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free pages of glibc's arenas to the system.
    unsafe {
        libc::malloc_trim(0);
    }
}

pub fn ingest(
    root: &Path,
    out: &Path,
    opts: &IngestOptions,
    progress: &(dyn Fn(u64, u64, &str) + Sync),
) -> Result<IngestReport> {
    let inner = if opts.raw {
        "unprocessed"
    } else {
        "synchronized"
    };
    let Discovered {
        sequences: mut all,
        rejected,
    } = discover_with(root, inner)?;
    if all.is_empty() && rejected.is_empty() {
        return Err(IngestError::parse(
            root,
            format!(
                "no sequences: expected <root>/kinect/<seq>/{inner} or <root>/cmu/<seq>/{inner}"
            ),
        ));
    }
    for name in opts.offsets.per_sequence.keys() {
        if !opts.raw {
            return Err(IngestError::Usage(
                "--offset applies to raw recordings: add --raw".into(),
            ));
        }
        if !all.iter().any(|s| &s.name == name) {
            return Err(IngestError::Usage(format!(
                "--offset names {name}, which is not a raw sequence under {}",
                root.display()
            )));
        }
    }
    if opts.offsets.all.is_some() && !opts.raw {
        return Err(IngestError::Usage(
            "--offset applies to raw recordings: add --raw".into(),
        ));
    }
    if opts.raw && opts.recompute_homography {
        return Err(IngestError::Usage("--recompute-homography is implied by --raw (raw homographies always come from the video)".into()));
    }
    for name in opts.wearer_map.keys() {
        if !all
            .iter()
            .any(|s| s.capture == Capture::Panoptic && &s.name == name)
        {
            return Err(IngestError::Usage(format!(
                "--wearer-map names {name}, which is not a cmu sequence under {}",
                root.display()
            )));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| IngestError::io(out, e))?;
    let manifest_path = out.join("manifest.json");
    let previous = if manifest_path.exists() {
        Some(Manifest::read(&manifest_path)?)
    } else {
        None
    };
    if let Some((k, n)) = opts.shard {
        all = all
            .into_iter()
            .enumerate()
            .filter(|(i, _)| i % n == k)
            .map(|(_, s)| s)
            .collect();
    }
    for c in Capture::ALL {
        you2me_core::atomic::sweep_temporaries(&out.join(c.name()));
    }
    let total = all.len() as u64;
    let done = AtomicU64::new(0);
    let run = |seq: &SequenceDir| -> (
        SequenceDir,
        std::result::Result<(ManifestEntry, bool), IngestError>,
    ) {
        let sopts = SequenceOptions {
            wearer_override: opts.wearer_map.get(&seq.name).copied(),
            images: !opts.no_images,
            recompute_homography: opts.recompute_homography,
            scene: opts.scene.clone(),
            level_kinect: opts.level_kinect,
        };
        let rel = format!("{}/{}.mcap", seq.capture.name(), seq.name);
        let target = out.join(&rel);
        let ropts = raw::RawOptions {
            wearer_override: sopts.wearer_override,
            images: sopts.images,
            offset: opts.offsets.get(&seq.name),
            scene: opts.scene.clone(),
            level_kinect: opts.level_kinect,
        };
        let result = (|| {
            let ih = if opts.raw {
                raw::input_hash(seq, &ropts)?
            } else {
                release::input_hash(seq, &sopts)?
            };
            if let Some(prev) = previous
                .as_ref()
                .and_then(|m| m.find(seq.capture, &seq.name))
            {
                if prev.input_hash == ih && target.exists() && file_sha256(&target)? == prev.sha256
                {
                    return Ok((prev.clone(), true));
                }
            }
            let mut entry = if opts.raw {
                raw::ingest_raw_sequence(seq, &target, &ropts)?
            } else {
                release::ingest_sequence(seq, &target, &sopts)?
            };
            entry.file = rel.clone();
            entry.release_name = seq.release_name.clone();
            entry.sha256 = file_sha256(&target)?;
            entry.input_hash = ih;
            Ok((entry, false))
        })();
        release_freed_memory();
        let d = done.fetch_add(1, Ordering::SeqCst) + 1;
        progress(d, total, &seq.name);
        (seq.clone(), result)
    };
    let results: Vec<_> = if opts.jobs == 1 {
        all.iter().map(run).collect()
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.jobs)
            .build()
            .map_err(|e| {
                IngestError::Usage(format!("cannot start {} worker threads: {e}", opts.jobs))
            })?;
        pool.install(|| all.par_iter().map(run).collect())
    };
    let mut manifest = previous.clone().unwrap_or_default();
    manifest.tool_version = you2me_core::TOOL_VERSION.to_string();
    manifest.release_root = root.display().to_string();
    let mut report = IngestReport {
        manifest: Manifest::default(),
        ingested: vec![],
        skipped: vec![],
    };
    let mut failures = Vec::new();
    let mut first_error = None;
    for (seq, r) in results {
        manifest
            .sequences
            .retain(|e| !(e.capture == seq.capture && e.sequence == seq.name));
        manifest
            .failed
            .retain(|f| !(f.capture == seq.capture && f.sequence == seq.name));
        match r {
            Ok((entry, skipped)) => {
                if skipped {
                    report.skipped.push(seq.name.clone())
                } else {
                    report.ingested.push(seq.name.clone())
                }
                manifest.sequences.push(entry);
            }
            Err(e) => {
                let _ = std::fs::remove_file(out.join(format!(
                    "{}/{}.mcap",
                    seq.capture.name(),
                    seq.name
                )));
                failures.push(Failure {
                    sequence: seq.name.clone(),
                    capture: seq.capture,
                    error: e.to_string(),
                });
                if first_error.is_none() {
                    first_error = Some(e);
                }
            }
        }
    }
    for r in rejected {
        manifest
            .failed
            .retain(|f| !(f.capture == r.capture && f.sequence == r.folder));
        failures.push(Failure {
            sequence: r.folder,
            capture: r.capture,
            error: r.error.to_string(),
        });
        if first_error.is_none() {
            first_error = Some(r.error);
        }
    }
    // Sequences that vanished from the release root leave the manifest (unless sharded).
    if opts.shard.is_none() {
        let present = discover_with(root, inner)?.sequences;
        manifest.sequences.retain(|e| {
            present
                .iter()
                .any(|s| s.capture == e.capture && s.name == e.sequence)
        });
    }
    manifest
        .sequences
        .sort_by(|a, b| (a.capture, &a.sequence).cmp(&(b.capture, &b.sequence)));
    manifest.failed.extend(failures);
    manifest
        .failed
        .sort_by(|a, b| (a.capture, &a.sequence).cmp(&(b.capture, &b.sequence)));
    if let (Some(e), false) = (first_error, opts.keep_going) {
        // Keep what finished: write the manifest of the good sequences, then fail.
        manifest.write(&manifest_path)?;
        return Err(e);
    }
    manifest.write(&manifest_path)?;
    report.manifest = manifest;
    Ok(report)
}

/// Paths of the MCAP files of a data folder, from its manifest.
pub fn data_files(data: &Path) -> Result<Vec<(ManifestEntry, PathBuf)>> {
    let m = Manifest::read(&data.join("manifest.json"))?;
    Ok(m.sequences
        .iter()
        .map(|e| (e.clone(), data.join(&e.file)))
        .collect())
}
