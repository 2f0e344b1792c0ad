//! Scoring one sequence frame block by frame block ([`SequenceScorer`]), with its per-frame errors
//! kept in memory or spilled to disk.

use super::*;

/// One sequence scored by [`score_sequence`] or a [`SequenceScorer`]: what [`summarise`]
/// needs, without the poses, so a caller can score sequence after sequence and keep only
/// these (the per-frame, per-joint errors for the table, possibly spilled to disk, and the
/// sequence's numbers).
#[derive(Debug, Clone)]
pub struct ScoredSequence {
    pub capture: Capture,
    pub sequence: String,
    pub activity: Activity,
    pub protocol: Protocol,
    pub(crate) score: SequenceScore,
    pub(crate) errors: ErrorValues,
}

impl ScoredSequence {
    /// The per-frame per-joint errors (cm), frame-major, NaN where the protocol excluded the
    /// value: the rows `errors.parquet` gets for this sequence.
    pub fn errors_cm(&self) -> &ErrorValues {
        &self.errors
    }
}

// one per sequence being scored, never in a large collection: the size gap costs nothing
#[allow(clippy::large_enum_variant)]
pub(crate) enum ProtocolScorer {
    You2Me(you2me::Scorer),
    Clean(clean::Scorer),
}

/// Where a [`SequenceScorer`] puts the per-frame errors.
pub(crate) enum ErrorSink {
    Memory(Vec<f64>),
    /// Appended block by block; `offset` is the index of the sequence's first value.
    Spill {
        spill: std::sync::Arc<ErrorSpill>,
        offset: Option<u64>,
        block: Vec<f64>,
    },
}

/// Scores one sequence block by block, in frame order, so that a caller streaming a long
/// sequence holds one block of poses, not the sequence. Both protocols need the ground-truth
/// shoulder widths of the whole sequence first ([`ShoulderWidths`], one pass over the ground
/// truth): the clean protocol for its scale, the `you2me` protocol for the size of a
/// person-centric prediction.
pub struct SequenceScorer {
    capture: Capture,
    /// The released size of a person-centric prediction under `you2me`.
    size: f64,
    sequence: String,
    activity: Activity,
    protocol: Protocol,
    joints: usize,
    /// Frames pushed so far.
    frames: usize,
    inner: ProtocolScorer,
    sink: ErrorSink,
}

impl SequenceScorer {
    /// `fallback`: the person-centric pose a missing prediction is scored as (`clean`);
    /// `spill`: park the per-frame errors there instead of in memory.
    pub fn new(
        capture: Capture,
        sequence: &str,
        activity: Activity,
        protocol: Protocol,
        widths: &ShoulderWidths,
        fallback: Option<&PersonCentricPose>,
        spill: Option<std::sync::Arc<ErrorSpill>>,
    ) -> Result<SequenceScorer, EvalError> {
        let inner = match protocol {
            Protocol::You2Me => ProtocolScorer::You2Me(you2me::Scorer::new(capture)),
            Protocol::Clean => {
                let scorer = clean::Scorer::new(capture, widths, fallback).map_err(|why| {
                    EvalError::Degenerate {
                        capture: capture.name().into(),
                        sequence: sequence.into(),
                        why,
                    }
                })?;
                ProtocolScorer::Clean(scorer)
            }
        };
        Ok(SequenceScorer {
            capture,
            size: widths.person_centric_size(),
            sequence: sequence.to_string(),
            activity,
            protocol,
            joints: capture.joint_set().len(),
            frames: 0,
            inner,
            sink: match spill {
                None => ErrorSink::Memory(Vec::new()),
                Some(spill) => ErrorSink::Spill {
                    spill,
                    offset: None,
                    block: Vec::new(),
                },
            },
        })
    }

    fn joint_count(&self, frame: usize, what: &'static str, got: usize) -> EvalError {
        EvalError::JointCount {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            frame,
            what,
            got,
            expected: self.joints,
        }
    }

    /// Score the next frames: ground truth, its confidence (where the capture has one) and
    /// the prediction, one of each per frame.
    pub fn push(
        &mut self,
        gt: &[ReleasedPose],
        confidence: Option<&[Vec<f64>]>,
        pred: &PredictedPoses,
    ) -> Result<(), EvalError> {
        let first = self.frames;
        if pred.len() != gt.len() {
            return Err(EvalError::FrameCount {
                capture: self.capture.name().into(),
                sequence: self.sequence.clone(),
                predicted: first + pred.len(),
                ground_truth: first + gt.len(),
            });
        }
        if let Some(c) = confidence {
            if c.len() != gt.len() {
                return Err(EvalError::ConfidenceFrames {
                    capture: self.capture.name().into(),
                    sequence: self.sequence.clone(),
                    got: first + c.len(),
                    expected: first + gt.len(),
                });
            }
        }
        for f in 0..gt.len() {
            let frame = first + f + 1;
            if gt[f].len() != self.joints {
                return Err(self.joint_count(frame, "ground truth", gt[f].len()));
            }
            let predicted = pred.get(f).points().len();
            if predicted != self.joints {
                return Err(self.joint_count(frame, "prediction", predicted));
            }
            if let Some(c) = confidence {
                if c[f].len() != self.joints {
                    return Err(self.joint_count(frame, "confidence", c[f].len()));
                }
            }
        }
        let out = match &mut self.sink {
            ErrorSink::Memory(v) => v,
            ErrorSink::Spill { block, .. } => {
                block.clear();
                block
            }
        };
        for f in 0..gt.len() {
            match &mut self.inner {
                ProtocolScorer::You2Me(s) => match pred.get(f) {
                    PredictedPose::Capture(p) => s.push(&gt[f], p, out),
                    PredictedPose::PersonCentric(p) => {
                        // The original script scores predictions in its canonical frame
                        // (SpineMid at the origin, shoulders along z, hands at -x), which is
                        // where this puts a person-centric pose.
                        s.push(
                            &gt[f],
                            &person_centric_to_released(self.capture, p, self.size),
                            out,
                        )
                    }
                },
                ProtocolScorer::Clean(s) => s
                    .push(
                        &gt[f],
                        confidence.map(|c| c[f].as_slice()),
                        pred.get(f),
                        out,
                    )
                    .map_err(|why| EvalError::Degenerate {
                        capture: self.capture.name().into(),
                        sequence: self.sequence.clone(),
                        why,
                    })?,
            }
        }
        let joints = self.joints;
        if let ErrorSink::Spill {
            spill,
            offset,
            block,
        } = &mut self.sink
        {
            let appended = spill.append(block).and_then(|at| {
                match offset.map(|o| o + (first * joints) as u64) {
                    None => {
                        *offset = Some(at);
                        Ok(())
                    }
                    Some(o) if o == at => Ok(()),
                    Some(_) => Err(std::io::Error::other(
                        "another sequence wrote to the spill in between",
                    )),
                }
            });
            if let Err(e) = appended {
                return Err(self.spill_error(e));
            }
        }
        self.frames += gt.len();
        Ok(())
    }

    fn spill_error(&self, e: std::io::Error) -> EvalError {
        EvalError::Degenerate {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            why: format!("cannot park the per-frame errors in a temporary file: {e}"),
        }
    }

    /// The sequence's numbers and errors; an error for a sequence of no frames, or when the
    /// protocol cannot scale it.
    pub fn finish(self) -> Result<ScoredSequence, EvalError> {
        let degenerate = |why: String| EvalError::Degenerate {
            capture: self.capture.name().into(),
            sequence: self.sequence.clone(),
            why,
        };
        if self.frames == 0 {
            return Err(EvalError::EmptySequence {
                capture: self.capture.name().into(),
                sequence: self.sequence.clone(),
            });
        }
        let (score, scale) = match self.inner {
            ProtocolScorer::You2Me(s) => {
                let r = s.scale().map_err(degenerate)?;
                (s.finish().map_err(degenerate)?, r)
            }
            ProtocolScorer::Clean(s) => (s.finish(), 1.0),
        };
        let len = self.frames * self.joints;
        let errors = match self.sink {
            ErrorSink::Memory(mut v) => {
                if scale != 1.0 {
                    for e in &mut v {
                        *e *= scale;
                    }
                }
                ErrorValues::Memory(v)
            }
            ErrorSink::Spill { spill, offset, .. } => ErrorValues::Spilled {
                spill,
                offset: offset.unwrap_or(0),
                len,
                scale,
            },
        };
        Ok(ScoredSequence {
            capture: self.capture,
            sequence: self.sequence,
            activity: self.activity,
            protocol: self.protocol,
            score,
            errors,
        })
    }
}
