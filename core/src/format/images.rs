//! The JPEG frames of a sequence: all at once or streamed a few frames ahead ([`ImageStream`]).

use super::*;

/// The JPEG bytes of every frame (`/camera/image`), in frame order; an error when the file was
/// ingested with `--no-images` or a frame is missing.
pub fn load_images(path: &Path) -> Result<Vec<Vec<u8>>> {
    guarded(path, || load_images_unguarded(path))
}

pub(crate) fn load_images_unguarded(path: &Path) -> Result<Vec<Vec<u8>>> {
    let (meta, n) = image_meta(path)?;
    let mut out: Vec<Option<Vec<u8>>> = vec![None; n];
    stream_messages(
        path,
        u64::MAX,
        &|t| t == topics::IMAGE,
        &mut |_topic, _schema, _log_ns, data| {
            let (frame, bytes) = image_of(path, &meta, n, data)?;
            out[frame - 1] = Some(bytes);
            Ok(true)
        },
    )?;
    out.into_iter()
        .enumerate()
        .map(|(i, b)| {
            b.ok_or_else(|| CoreError::format(path, format!("frame {}: no image", i + 1)))
        })
        .collect()
}

/// The JPEG bytes of the listed frames (1-based, any order, repeats allowed), in the order
/// asked; the walk over the file stops once every asked frame was seen. An error names a frame
/// outside the sequence or without an image.
pub fn load_images_of(path: &Path, frames: &[usize]) -> Result<Vec<Vec<u8>>> {
    guarded(path, || {
        let (meta, n) = image_meta(path)?;
        if frames.is_empty() {
            return Ok(Vec::new());
        }
        if let Some(&f) = frames.iter().find(|&&f| f == 0 || f > n) {
            return Err(CoreError::format(
                path,
                format!("frame {f}: the sequence has frames 1..={n}"),
            ));
        }
        let mut wanted: BTreeMap<usize, Option<Vec<u8>>> =
            frames.iter().map(|&f| (f, None)).collect();
        let mut missing = wanted.len();
        stream_messages(
            path,
            u64::MAX,
            &|t| t == topics::IMAGE,
            &mut |_topic, _schema, _log_ns, data| {
                let (frame, bytes) = image_of(path, &meta, n, data)?;
                if let Some(slot @ None) = wanted.get_mut(&frame) {
                    *slot = Some(bytes);
                    missing -= 1;
                }
                Ok(missing > 0)
            },
        )?;
        frames
            .iter()
            .map(|f| {
                wanted[f]
                    .clone()
                    .ok_or_else(|| CoreError::format(path, format!("frame {f}: no image")))
            })
            .collect()
    })
}

/// The metadata and frame count of a file whose images are wanted.
pub(crate) fn image_meta(path: &Path) -> Result<(SequenceMeta, usize)> {
    let meta = meta_of_file(path)?;
    if !meta.has_images {
        return Err(CoreError::format(
            path,
            "ingested without images (--no-images); re-ingest to use the frames",
        ));
    }
    let n = frames_within_file(path, &meta)?;
    Ok((meta, n))
}

/// The frame number (1-based, from the image's time stamp) and JPEG bytes of an image message.
pub(crate) fn image_of(
    path: &Path,
    meta: &SequenceMeta,
    frames: usize,
    data: &[u8],
) -> Result<(usize, Vec<u8>)> {
    #[derive(Deserialize)]
    struct Img {
        timestamp: Stamp,
        data: String,
    }
    #[derive(Deserialize)]
    struct Stamp {
        sec: u64,
        nsec: u64,
    }
    let img: Img = serde_json::from_slice(data).map_err(|e| CoreError::Json {
        path: path.to_path_buf(),
        source: e,
    })?;
    let t = img.timestamp.sec as f64 + img.timestamp.nsec as f64 * 1e-9;
    let frame = (t * meta.fps).round() as usize + 1;
    if frame == 0 || frame > frames {
        return Err(CoreError::format(
            path,
            format!("image at {t} s is outside the sequence"),
        ));
    }
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(img.data.as_bytes())
        .map_err(|e| CoreError::format(path, format!("frame {frame}: bad base64 image: {e}")))?;
    Ok((frame, bytes))
}

/// The JPEG bytes of a sequence's frames (`/camera/image`) one at a time, in frame order, for
/// a method that takes a long sequence's frames as it predicts: a reader thread walks the
/// file and stays at most [`ImageStream::AHEAD`] frames ahead, so memory holds those frames,
/// not the sequence. The file's images must come in frame order, as [`SequenceWriter`]
/// writes them. Dropping the stream stops the thread.
pub struct ImageStream {
    path: PathBuf,
    next: usize,
    frames: usize,
    images: Option<std::sync::mpsc::Receiver<Result<Vec<u8>>>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl ImageStream {
    /// Frames the reader thread may hold ahead of the consumer.
    pub const AHEAD: usize = 32;

    pub fn open(path: &Path) -> Result<ImageStream> {
        let (meta, n) = image_meta(path)?;
        let (send, images) = std::sync::mpsc::sync_channel(Self::AHEAD);
        let file = path.to_path_buf();
        let reader = std::thread::Builder::new()
            .name("image-stream".into())
            .spawn(move || {
                let walked = guarded(&file, || {
                    let mut next = 1usize;
                    stream_messages(&file, u64::MAX, &|t| t == topics::IMAGE, &mut |_topic, _schema, _log_ns, data| {
                        let (frame, bytes) = image_of(&file, &meta, n, data)?;
                        if frame != next {
                            return Err(CoreError::format(
                                &file,
                                format!("frame {frame}: image where the one of frame {next} was due (the file is not in frame order; re-ingest it)"),
                            ));
                        }
                        next += 1;
                        // a send fails once the consumer has dropped the stream: stop reading
                        Ok(send.send(Ok(bytes)).is_ok())
                    })
                });
                if let Err(e) = walked {
                    let _ = send.send(Err(e));
                }
            })
            .map_err(|e| CoreError::io(path, e))?;
        Ok(ImageStream {
            path: path.to_path_buf(),
            next: 0,
            frames: n,
            images: Some(images),
            reader: Some(reader),
        })
    }

    /// The JPEG bytes of the next frame.
    pub fn next_frame(&mut self) -> Result<Vec<u8>> {
        let frame = self.next + 1;
        if frame > self.frames {
            return Err(CoreError::format(
                &self.path,
                format!("frame {frame}: past the sequence's {} frames", self.frames),
            ));
        }
        match self.images.as_ref().and_then(|rx| rx.recv().ok()) {
            Some(Ok(bytes)) => {
                self.next += 1;
                Ok(bytes)
            }
            Some(Err(e)) => {
                self.images = None;
                Err(e)
            }
            None => Err(CoreError::format(
                &self.path,
                format!("frame {frame}: no image"),
            )),
        }
    }
}

impl Drop for ImageStream {
    fn drop(&mut self) {
        drop(self.images.take());
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}
