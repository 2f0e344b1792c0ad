//! Reading a sequence: whole ([`load_sequence`]), in blocks of frames ([`stream_sequence`]) or the
//! wearer's poses alone.

use super::*;

/// Load a sequence (everything but the images), streaming: memory holds the per-frame
/// values and one chunk of the file, whatever the file's size (images are skipped unread).
pub fn load_sequence(path: &Path) -> Result<SequenceData> {
    let mut whole = None;
    guarded(path, || {
        read_blocks(path, usize::MAX, &mut |block| {
            whole = Some(block);
            Ok(true)
        })
    })?;
    // A sequence of 0 frames still yields its one (empty) block.
    whole.ok_or_else(|| CoreError::format(path, "no frames block (internal)"))
}

/// Frames per block of [`stream_sequence`] unless the caller asks otherwise: about 4 MB of
/// values for a Kinect sequence (the peak memory of `eval` grows with it, up to this length).
pub const DEFAULT_BLOCK_FRAMES: usize = 1024;

/// Read a sequence block by block: `f` gets frames `first_frame .. first_frame + frames()` as
/// a [`SequenceData`] of at most `block_frames` frames, in order, so that memory holds one
/// block (plus one chunk of the file) however long the sequence is. A sequence of 0 frames
/// gives one empty block. The file's messages must come in frame order, as
/// [`SequenceWriter`] writes them; a message of a frame before the current block is an error
/// naming both frames. Errors from `f` are returned as they are, with the same record checks
/// and panic guard as [`load_sequence`].
pub fn stream_sequence<E: From<CoreError>>(
    path: &Path,
    block_frames: usize,
    mut f: impl FnMut(SequenceData) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        read_blocks(path, block_frames.max(1), &mut |block| {
            caller.keep(f(block))
        })
    });
    caller.finish(walked)
}

/// Call `f(frame index (0-based), released wearer pose, its confidence)` for every frame of a
/// sequence, reading only the released wearer topic: the cheap first pass of a streaming
/// evaluation, which needs sequence-wide statistics (median shoulder widths) before it
/// scores the first frame. Frames must come in order, each once.
pub fn stream_wearer_released<E: From<CoreError>>(
    path: &Path,
    mut f: impl FnMut(usize, &ReleasedPose, Option<&[f64]>) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    let mut caller = CallerError::new();
    let walked = guarded(path, || {
        let meta = meta_of_file(path)?;
        let n = frames_within_file(path, &meta)?;
        let set = meta.capture.joint_set();
        let mut next = 0usize;
        stream_messages(
            path,
            u64::MAX,
            &|t| t == topics::WEARER_RELEASED,
            &mut |_topic, _schema, _log_ns, data| {
                let p: PoseMsg = serde_json::from_slice(data).map_err(|e| CoreError::Json {
                    path: path.to_path_buf(),
                    source: e,
                })?;
                if p.frame as usize != next + 1 {
                    return Err(CoreError::format(
                    path,
                    format!("frame {}: released wearer pose where frame {} was due (the file is not in frame order)", p.frame, next + 1),
                ));
                }
                let pose = pose_of(path, set, &p)?;
                next += 1;
                caller.keep(f(next - 1, &pose, p.confidence.as_deref()))
            },
        )?;
        if !caller.failed() && next != n {
            return Err(CoreError::format(
                path,
                format!("frame {}: no released wearer pose message", next + 1),
            ));
        }
        Ok(())
    });
    caller.finish(walked)
}

/// The pose of a `you2me.Pose3D` message, its value count checked against the joint set.
pub(crate) fn pose_of<C>(path: &Path, set: JointSet, p: &PoseMsg) -> Result<Joints<C>> {
    let bad = |what: &str| CoreError::format(path, format!("frame {}: {what}", p.frame));
    if p.positions.len() != 3 * set.len() {
        return Err(bad("pose has the wrong number of values"));
    }
    unflatten(&from_nullable(&p.positions))
        .map(Joints::new)
        .ok_or_else(|| bad("bad pose"))
}

/// The per-frame slots of frames `start .. start + len` while their messages arrive.
pub(crate) struct BlockSlots {
    start: usize,
    wearer_released: Vec<Option<ReleasedPose>>,
    wearer_conf: Vec<Option<Vec<f64>>>,
    wearer_pc: Vec<Option<PersonCentricPose>>,
    body_frames: Vec<Option<BodyFrame>>,
    interactee: Vec<Option<ReleasedPose>>,
    keypoints: Vec<Option<KeypointsMsg>>,
    homography: Vec<Option<Vec<f64>>>,
    scene: Vec<Option<Vec<f32>>>,
}

impl BlockSlots {
    fn new(start: usize, len: usize) -> Self {
        BlockSlots {
            start,
            wearer_released: vec![None; len],
            wearer_conf: vec![None; len],
            wearer_pc: vec![None; len],
            body_frames: vec![None; len],
            interactee: vec![None; len],
            keypoints: vec![None; len],
            homography: vec![None; len],
            scene: vec![None; len],
        }
    }

    fn len(&self) -> usize {
        self.wearer_pc.len()
    }

    /// The finished block, or an error naming the first frame (1-based) that lacks a message;
    /// `later` is the frame whose message closed the block early, if one did.
    fn into_block(
        self,
        path: &Path,
        meta: &SequenceMeta,
        later: Option<u32>,
    ) -> Result<SequenceData> {
        let start = self.start;
        fn all<T>(
            path: &Path,
            start: usize,
            v: Vec<Option<T>>,
            what: &str,
            later: Option<u32>,
        ) -> Result<Vec<T>> {
            let mut out = Vec::with_capacity(v.len());
            for (i, x) in v.into_iter().enumerate() {
                out.push(x.ok_or_else(|| {
                    let frame = start + i + 1;
                    CoreError::format(path, match later {
                        Some(l) => format!("frame {frame}: no {what} message before one of frame {l} (the file is not in frame order, or lacks it)"),
                        None => format!("frame {frame}: no {what} message"),
                    })
                })?);
            }
            Ok(out)
        }
        let n = self.len();
        let has_conf = n > 0 && self.wearer_conf.iter().all(|c| c.is_some());
        let interactee_released = if meta.has_interactee_3d {
            Some(all(path, start, self.interactee, "interactee pose", later)?)
        } else {
            None
        };
        let scene = if meta.scene_extractor.is_some() {
            Some(all(path, start, self.scene, "scene feature", later)?)
        } else {
            None
        };
        Ok(SequenceData {
            wearer_released: all(
                path,
                start,
                self.wearer_released,
                "released wearer pose",
                later,
            )?,
            wearer_confidence: if has_conf {
                Some(self.wearer_conf.into_iter().flatten().collect())
            } else {
                None
            },
            wearer_pc: all(
                path,
                start,
                self.wearer_pc,
                "person-centric wearer pose",
                later,
            )?,
            body_frames: self.body_frames,
            interactee_released,
            keypoints: all(path, start, self.keypoints, "keypoints", later)?,
            homography: all(path, start, self.homography, "homography", later)?,
            scene,
            first_frame: start,
            meta: meta.clone(),
        })
    }
}

/// The reader behind [`load_sequence`] and [`stream_sequence`]; `f` returns whether to go on.
pub(crate) fn read_blocks(
    path: &Path,
    block_frames: usize,
    f: &mut dyn FnMut(SequenceData) -> Result<bool>,
) -> Result<()> {
    let meta = meta_of_file(path)?;
    let n = frames_within_file(path, &meta)?;
    let set = meta.capture.joint_set();
    let bad = |frame: u32, what: &str| CoreError::format(path, format!("frame {frame}: {what}"));
    let block_len = |start: usize| block_frames.min(n - start);
    let mut slots = BlockSlots::new(0, block_len(0));
    let mut stopped = false;
    let wanted = |t: &str| {
        matches!(
            t,
            topics::WEARER_RELEASED
                | topics::WEARER_PERSON_CENTRIC
                | topics::INTERACTEE_RELEASED
                | topics::INTERACTEE_KEYPOINTS
                | topics::HOMOGRAPHY
                | topics::SCENE_FEATURE
        )
    };
    stream_messages(
        path,
        u64::MAX,
        &wanted,
        &mut |topic, _schema, _log_ns, data| {
            let json_err = |e| CoreError::Json {
                path: path.to_path_buf(),
                source: e,
            };
            // Every message names its frame; find (and, moving forward, open) its block.
            let mut slot = |frame: u32| -> Result<Option<usize>> {
                if frame == 0 || frame as usize > n {
                    return Err(bad(frame, "frame number outside 1..=frames"));
                }
                let i = frame as usize - 1;
                if i < slots.start {
                    return Err(bad(
                    frame,
                    &format!("message after one of frame {}: the file is not in frame order (re-ingest it)", slots.start + 1),
                ));
                }
                while i >= slots.start + slots.len() {
                    let next = slots.start + slots.len();
                    let done =
                        std::mem::replace(&mut slots, BlockSlots::new(next, block_len(next)));
                    if !f(done.into_block(path, &meta, Some(frame))?)? {
                        stopped = true;
                        return Ok(None);
                    }
                }
                Ok(Some(i - slots.start))
            };
            match topic {
                topics::WEARER_RELEASED
                | topics::WEARER_PERSON_CENTRIC
                | topics::INTERACTEE_RELEASED => {
                    let p: PoseMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(p.frame)? else {
                        return Ok(false);
                    };
                    match topic {
                        topics::WEARER_RELEASED => {
                            slots.wearer_released[i] = Some(pose_of(path, set, &p)?);
                            slots.wearer_conf[i] = p.confidence;
                        }
                        topics::WEARER_PERSON_CENTRIC => {
                            slots.wearer_pc[i] = Some(pose_of(path, set, &p)?);
                            slots.body_frames[i] = p.body_frame;
                        }
                        _ => slots.interactee[i] = Some(pose_of(path, set, &p)?),
                    }
                }
                topics::INTERACTEE_KEYPOINTS => {
                    let k: KeypointsMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(k.frame)? else {
                        return Ok(false);
                    };
                    if k.keypoints.len() != 75 {
                        return Err(bad(k.frame, "keypoints must have 75 values"));
                    }
                    slots.keypoints[i] = Some(k);
                }
                topics::HOMOGRAPHY => {
                    let h: HomographyMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(h.frame)? else {
                        return Ok(false);
                    };
                    if h.values.len() != 135 {
                        return Err(bad(h.frame, "homography stack must have 135 values"));
                    }
                    slots.homography[i] = Some(h.values);
                }
                topics::SCENE_FEATURE => {
                    let s: SceneFeatureMsg = serde_json::from_slice(data).map_err(json_err)?;
                    let Some(i) = slot(s.frame)? else {
                        return Ok(false);
                    };
                    slots.scene[i] = Some(s.values);
                }
                _ => {}
            }
            Ok(true)
        },
    )?;
    if stopped {
        return Ok(());
    }
    // The last block, and any blocks after the last message (whose frames lack messages: the
    // first of them is reported).
    loop {
        let next = slots.start + slots.len();
        let last = next >= n;
        let done = std::mem::replace(
            &mut slots,
            BlockSlots::new(next, if last { 0 } else { block_len(next) }),
        );
        if !f(done.into_block(path, &meta, None)?)? || last {
            return Ok(());
        }
    }
}
