//! Per capture: the clock offset and the wearer, estimated or given, and the records of each frame.

use super::*;

/// (estimate, wearer margin, detail) of an estimated alignment; `None` for overrides.
pub(crate) type Estimate = Option<(SyncEstimate, Option<f64>, String)>;

pub(crate) fn check_skeleton_size(path: &Path) -> Result<()> {
    let md = std::fs::metadata(path).map_err(|e| IngestError::io(path, e))?;
    if md.len() > MAX_SKELETON_CSV_BYTES {
        return Err(IngestError::parse(
            path,
            format!(
                "{} bytes: larger than the limit of {MAX_SKELETON_CSV_BYTES}",
                md.len()
            ),
        ));
    }
    Ok(())
}

/// The video's side of the alignment, as the skeleton readers need it.
pub(crate) struct VideoTiming<'a> {
    pub(crate) fps: f64,
    /// Frames in the video.
    pub(crate) frames: usize,
    /// The camera's rotation rate at each frame (from the homographies), which a wearer's
    /// trunk rotation is matched against.
    pub(crate) rotation_rates: &'a [[f64; 3]],
}

/// What a skeleton reader records besides its streams: the inputs' hashes (for resuming) and
/// the warnings for the manifest.
pub(crate) struct Record<'a> {
    pub(crate) hashes: &'a mut BTreeMap<String, String>,
    pub(crate) warnings: &'a mut Vec<String>,
}

pub(crate) fn kinect(
    seq: &SequenceDir,
    raw_dir: &Path,
    video: &VideoTiming,
    opts: &RawOptions,
    record: &mut Record,
) -> Result<(OffsetOverride, Estimate, Resampled)> {
    let (fps, n_video, camera_rates) = (video.fps, video.frames, video.rotation_rates);
    let (hashes, warnings) = (&mut *record.hashes, &mut *record.warnings);
    let wearer_csv = raw_dir.join("kinect_skeleton.csv");
    // every sample checked and hashed; kept: its time and the trunk's integrated rotation
    let first_pass = |p: &Path,
                      hashes: &mut BTreeMap<String, String>,
                      key: &str|
     -> Result<(Vec<f64>, Vec<[f64; 3]>)> {
        check_skeleton_size(p)?;
        hashes.insert(key.into(), crate::file_sha256(p)?);
        let (mut times, mut trunk) = (Vec::new(), Vec::new());
        let mut integrator = you2me_features::TrunkIntegrator::default();
        for sample in you2me_features::KinectCsv::open(p).map_err(|e| feature_err(p, e))? {
            let sample = sample.map_err(|e| feature_err(p, e))?;
            times.push(sample.t_s);
            trunk.push(integrator.push(you2me_features::kinect_trunk_frame(&sample)));
        }
        Ok((times, trunk))
    };
    if !wearer_csv.is_file() {
        return Err(IngestError::parse(
            &wearer_csv,
            "missing: a raw Kinect sequence needs the wearer's skeleton stream",
        ));
    }
    // first pass over the file: the sample times and the trunk's rotation (for the alignment)
    let (times, trunk) = first_pass(&wearer_csv, hashes, "skeleton")?;
    if times.len() < 2 {
        return Err(IngestError::parse(
            &wearer_csv,
            format!("{} sample(s): too few to resample", times.len()),
        ));
    }
    let (sync, estimate) = match opts.offset {
        Some(o) => (o, None),
        None => {
            let e = you2me_features::estimate_offset(camera_rates, fps, &times, &trunk).map_err(
                |e| {
                    IngestError::seq(
                        &seq.name,
                        format!("{e} (give --offset {}=SECONDS to align by hand)", seq.name),
                    )
                },
            )?;
            (
                sync_info(&e),
                Some((
                    e,
                    None,
                    format!(
                        "camera vs trunk rotation: correlation {:.3}, peak ratio {:.2}",
                        e.confidence, e.peak_ratio
                    ),
                )),
            )
        }
    };
    let wearer = Source::KinectCsv(CsvStream::new(&wearer_csv, &times));
    drop((times, trunk));
    let inter_csv = raw_dir.join("kinect_skeleton_interactee.csv");
    let interactee = if inter_csv.is_file() {
        let (times, _) = first_pass(&inter_csv, hashes, "skeleton-interactee")?;
        Some(Source::KinectCsv(CsvStream::new(&inter_csv, &times)))
    } else {
        warnings
            .push("no kinect_skeleton_interactee.csv: the interactee's 3D pose is absent".into());
        None
    };
    let people = Resampled {
        sync,
        fps,
        wearer,
        interactee,
        ids: None,
    };
    let missing = people.interactee_missing(n_video)?;
    if missing > 0 {
        warnings.push(format!(
            "{missing} video frame(s) outside the interactee's stream (NaN)"
        ));
    }
    Ok((sync, estimate, people))
}

pub(crate) fn panoptic(
    seq: &SequenceDir,
    raw_dir: &Path,
    video: &VideoTiming,
    opts: &RawOptions,
    record: &mut Record,
) -> Result<(OffsetOverride, Estimate, Resampled)> {
    let (fps, n_video, camera_rates) = (video.fps, video.frames, video.rotation_rates);
    let (hashes, warnings) = (&mut *record.hashes, &mut *record.warnings);
    let hd = raw_dir.join("hdPose3d");
    if !hd.is_dir() {
        return Err(IngestError::parse(
            &hd,
            "missing: a raw Panoptic sequence needs hdPose3d/body3DScene_{K}.json",
        ));
    }
    // first pass: every file checked and hashed; kept per body: sample times, files and the
    // trunk's rotation (for the alignment)
    let mut tracks = crate::hdpose::HdPoseTracks::read(&hd)?;
    hashes.insert("skeleton".into(), tracks.hash.clone());
    let by_id = &tracks.by_id;
    let unknown_id = |id: i64| {
        IngestError::seq(
            &seq.name,
            format!(
                "--wearer-map gives body id {id}, but the bodies' ids are {:?}",
                by_id.keys().collect::<Vec<_>>()
            ),
        )
    };
    let (wearer_id, sync, estimate) = match (opts.wearer_override, opts.offset) {
        (Some(id), Some(o)) => {
            if !by_id.contains_key(&id) {
                return Err(unknown_id(id));
            }
            (id, o, None)
        }
        _ => {
            // estimate the alignment for every candidate (or the given one)
            let mut results: Vec<(i64, std::result::Result<SyncEstimate, FeatureError>)> =
                Vec::new();
            for (id, track) in by_id {
                if opts.wearer_override.is_some_and(|w| w != *id) {
                    continue;
                }
                results.push((
                    *id,
                    you2me_features::estimate_offset(camera_rates, fps, &track.times, &track.trunk),
                ));
            }
            if let (Some(id), true) = (opts.wearer_override, results.is_empty()) {
                return Err(unknown_id(id));
            }
            // the body whose trunk matches the camera best must be accepted itself: a weaker,
            // unambiguous match of another body is no evidence when the best one was refused
            let best_of = |r: &std::result::Result<SyncEstimate, FeatureError>| match r {
                Ok(e) => Some(e.confidence),
                Err(FeatureError::SyncRefused { best, .. }) => *best,
                Err(_) => None,
            };
            let best = results
                .iter()
                .filter(|(_, r)| best_of(r).is_some())
                .max_by(|a, b| {
                    best_of(&a.1)
                        .unwrap_or(-1.0)
                        .total_cmp(&best_of(&b.1).unwrap_or(-1.0))
                });
            if let Some((id, Err(e))) = best {
                return Err(IngestError::seq(
                    &seq.name,
                    format!(
                        "body {id} turns with the camera best, but its alignment is refused: \
                         {e}; give --offset (and --wearer-map)"
                    ),
                ));
            }
            let mut ok: Vec<(i64, SyncEstimate)> = results
                .iter()
                .filter_map(|(id, r)| r.as_ref().ok().map(|e| (*id, *e)))
                .collect();
            ok.sort_by(|a, b| {
                b.1.confidence
                    .total_cmp(&a.1.confidence)
                    .then(a.0.cmp(&b.0))
            });
            let Some(&(best_id, best)) = ok.first() else {
                let why: Vec<String> = results
                    .iter()
                    .map(|(id, r)| {
                        format!(
                            "body {id}: {}",
                            r.as_ref().err().map(|e| e.to_string()).unwrap_or_default()
                        )
                    })
                    .collect();
                return Err(IngestError::seq(&seq.name, format!("no body's trunk turns with the camera ({}); give --offset and --wearer-map", why.join("; "))));
            };
            let second = ok.get(1).map(|x| x.1.confidence);
            let margin = second.map(|s| best.confidence - s);
            if opts.wearer_override.is_none() && margin.is_some_and(|m| m < MIN_WEARER_MARGIN) {
                return Err(IngestError::seq(
                    &seq.name,
                    format!(
                        "ambiguous wearer: bodies {} and {} correlate {:.3} and {:.3} with the camera (margin below {MIN_WEARER_MARGIN}); give --wearer-map",
                        best_id,
                        ok[1].0,
                        best.confidence,
                        ok[1].1.confidence
                    ),
                ));
            }
            let sync = opts.offset.unwrap_or(sync_info(&best));
            let detail = format!(
                "camera vs trunk rotation: correlation {:.3}, peak ratio {:.2}; next body {}",
                best.confidence,
                best.peak_ratio,
                second
                    .map(|s| format!("{s:.3}"))
                    .unwrap_or_else(|| "none".into())
            );
            let est = if opts.offset.is_some() {
                None
            } else {
                Some((best, margin.or(Some(best.confidence)), detail))
            };
            (best_id, sync, est)
        }
    };
    // the interactee: the other body present in most frames
    let interactee_id = by_id
        .iter()
        .filter(|(id, _)| **id != wearer_id)
        .max_by_key(|(id, t)| (t.times.len(), std::cmp::Reverse(**id)))
        .map(|(id, _)| *id);
    let mut stream_of = |id: i64| {
        tracks
            .stream(id)
            .ok_or_else(|| IngestError::seq(&seq.name, format!("internal: body {id} has no track")))
    };
    let wearer = Source::Panoptic(stream_of(wearer_id)?);
    let interactee = interactee_id
        .map(&mut stream_of)
        .transpose()?
        .map(Source::Panoptic);
    let people = Resampled {
        sync,
        fps,
        wearer,
        interactee,
        ids: Some((wearer_id, interactee_id)),
    };
    if interactee_id.is_some() {
        let missing = people.interactee_missing(n_video)?;
        if missing > 0 {
            warnings.push(format!(
                "{missing} video frame(s) without the interactee's body (NaN)"
            ));
        }
    } else {
        warnings.push("only one body in hdPose3d: the interactee's 3D pose is absent".into());
    }
    Ok((sync, estimate, people))
}
