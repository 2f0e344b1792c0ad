//! The release's camera-motion feature from frames, JPEG bytes or a video file.

use crate::dlt::{apply, dlt_homography};
use crate::FeatureError;
use nalgebra::Matrix3;
use opencv::core::{self, Mat, Size, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, video, videoio};
use rayon::prelude::*;
use std::cell::RefCell;
use std::path::Path;

/// Side of the feature image.
pub const SIZE: i32 = 100;

/// Dense flow algorithm between successive 100x100 frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Flow {
    /// OpenCV DIS optical flow, `PRESET_MEDIUM`.
    #[default]
    Dis,
    /// OpenCV Farneback (pyramid scale 0.5, 3 levels, window 15, 3 iterations, poly 5 / 1.2).
    Farneback,
    /// Pyramidal Lucas-Kanade tracked at the 289 grid points only (OpenCV
    /// `calcOpticalFlowPyrLK`, 9x9 window, 2 levels). Not the official dense flow, so not the
    /// default: the grid is all the fit reads, so the flow of the other 9,711 pixels is never
    /// computed. Points LK loses are left out of the fit.
    SparseLk,
}

/// [`Flow::SparseLk`]'s window side: on the synthetic test set 9 is as accurate as 15 at a
/// third of the cost (the cost is per window pixel, not per iteration).
const LK_WINDOW: i32 = 9;
/// [`Flow::SparseLk`]'s pyramid levels above the 100x100 image (one reaches motions of about
/// twice the window).
const LK_LEVELS: i32 = 1;

/// How the grid correspondences are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Fit {
    /// Normalised DLT on the inliers of the camera motion: start from the median flow, then
    /// refit on the points within max(0.3 px, 3 robust sigmas) of the current fit (up to 5
    /// rounds). The wearer's own arms and the interactee move on their own and fill much of a
    /// chest camera's view; the official all-point fit follows them.
    #[default]
    Robust,
    /// One normalised DLT on all 289 grid points (the official pipeline, plus normalisation).
    AllPoints,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct HomographyOptions {
    pub flow: Flow,
    pub fit: Fit,
}

/// The 289 grid points (x, y), 0-based pixels 9, 14, ..., 89 (MATLAB's 10, 15, ..., 90),
/// x fastest.
pub fn grid_points() -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(289);
    for y in (9..=89).step_by(5) {
        for x in (9..=89).step_by(5) {
            out.push([x as f64, y as f64]);
        }
    }
    out
}

/// Width and height from a JPEG's SOF marker, without decoding.
fn jpeg_size(b: &[u8]) -> Option<(usize, usize)> {
    if b.len() < 4 || b[0] != 0xFF || b[1] != 0xD8 {
        return None;
    }
    let mut i = 2;
    while i + 4 <= b.len() {
        if b[i] != 0xFF {
            return None;
        }
        let m = b[i + 1];
        if m == 0xFF {
            i += 1;
            continue;
        }
        if m == 0xD8 || (0xD0..=0xD7).contains(&m) || m == 0x01 {
            i += 2;
            continue;
        }
        let len = ((b[i + 2] as usize) << 8) | b[i + 3] as usize;
        if (0xC0..=0xCF).contains(&m) && m != 0xC4 && m != 0xC8 && m != 0xCC {
            if i + 9 > b.len() {
                return None;
            }
            let h = ((b[i + 5] as usize) << 8) | b[i + 6] as usize;
            let w = ((b[i + 7] as usize) << 8) | b[i + 8] as usize;
            return Some((w, h));
        }
        if m == 0xDA || len < 2 {
            return None;
        }
        i += 2 + len;
    }
    None
}

/// The `imdecode` flag that decodes in the DCT domain at the smallest scale (1/8, 1/4, 1/2)
/// whose output is still at least 100 pixels in both sides (libjpeg rounds sizes up).
pub fn reduced_grey_flag(bytes: &[u8]) -> i32 {
    let Some((w, h)) = jpeg_size(bytes) else {
        return imgcodecs::IMREAD_GRAYSCALE;
    };
    for (n, flag) in [
        (8, imgcodecs::IMREAD_REDUCED_GRAYSCALE_8),
        (4, imgcodecs::IMREAD_REDUCED_GRAYSCALE_4),
        (2, imgcodecs::IMREAD_REDUCED_GRAYSCALE_2),
    ] {
        if w.div_ceil(n) >= SIZE as usize && h.div_ceil(n) >= SIZE as usize {
            return flag;
        }
    }
    imgcodecs::IMREAD_GRAYSCALE
}

/// Decode JPEG bytes to grey at the reduced size chosen by [`reduced_grey_flag`] (the decode
/// alone: the floor the feature pipeline is measured against).
pub fn decode_reduced_grey(bytes: &[u8]) -> Result<Mat, FeatureError> {
    let buf = Vector::<u8>::from_slice(bytes);
    let m = imgcodecs::imdecode(&buf, reduced_grey_flag(bytes))
        .map_err(FeatureError::cv("imdecode"))?;
    if m.empty() {
        return Err(FeatureError::Input(format!(
            "{} bytes are not a decodable image",
            bytes.len()
        )));
    }
    Ok(m)
}

/// INTER_AREA to 100x100, then mirror left-right. A large frame is first box-reduced by the
/// largest integer factor that divides both sides and keeps them >= 100 (OpenCV's fast
/// integer INTER_AREA path; the two box filters nest, as the JPEG path's DCT reduction does).
fn to_feature(grey: &Mat) -> Result<Mat, FeatureError> {
    let (w, h) = (grey.cols(), grey.rows());
    let k = (2..=16)
        .rev()
        .find(|&k| w % k == 0 && h % k == 0 && w / k >= SIZE && h / k >= SIZE);
    let reduced;
    let src = match k {
        Some(k) => {
            let mut r = Mat::default();
            imgproc::resize(
                grey,
                &mut r,
                Size::new(w / k, h / k),
                0.0,
                0.0,
                imgproc::INTER_AREA,
            )
            .map_err(FeatureError::cv("resize"))?;
            reduced = r;
            &reduced
        }
        None => grey,
    };
    let mut small = Mat::default();
    imgproc::resize(
        src,
        &mut small,
        Size::new(SIZE, SIZE),
        0.0,
        0.0,
        imgproc::INTER_AREA,
    )
    .map_err(FeatureError::cv("resize"))?;
    let mut out = Mat::default();
    core::flip(&small, &mut out, 1).map_err(FeatureError::cv("flip"))?;
    Ok(out)
}

/// 100x100 grey, mirrored left-right, from JPEG bytes decoded at reduced size in the DCT domain
/// (`IMREAD_REDUCED_GRAYSCALE_2/4/8`, chosen so the decoded size stays >= 100) then resized
/// with INTER_AREA.
pub fn grey100_from_jpeg(bytes: &[u8]) -> Result<Mat, FeatureError> {
    to_feature(&decode_reduced_grey(bytes)?)
}

/// 100x100 grey, mirrored left-right, from a BGR (or already grey) video frame: converted to
/// grey first, then resized with INTER_AREA.
pub fn grey100_from_bgr(frame: &Mat) -> Result<Mat, FeatureError> {
    if frame.empty() {
        return Err(FeatureError::Input("empty frame".into()));
    }
    match frame.channels() {
        1 => to_feature(frame),
        3 => {
            let mut grey = Mat::default();
            imgproc::cvt_color_def(frame, &mut grey, imgproc::COLOR_BGR2GRAY)
                .map_err(FeatureError::cv("cvtColor"))?;
            to_feature(&grey)
        }
        c => Err(FeatureError::Input(format!(
            "frame with {c} channels (expected 1 or 3)"
        ))),
    }
}

thread_local! {
    static DIS: RefCell<Option<core::Ptr<video::DISOpticalFlow>>> = const { RefCell::new(None) };
}

/// The DIS flow field prev -> next (one DIS object per thread, made on first use).
fn dis_field(prev: &Mat, next: &Mat) -> Result<Mat, FeatureError> {
    let mut out = Mat::default();
    DIS.with(|cell| -> Result<(), FeatureError> {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            // MEDIUM with a sparser patch grid and fewer descent steps: on the synthetic
            // test set the grid error stays that of MEDIUM (tests/synth_homography.rs) at
            // a lower cost (benches/homography.rs)
            let mut dis = video::DISOpticalFlow::create(video::DISOpticalFlow_PRESET_MEDIUM)
                .map_err(FeatureError::cv("DIS create"))?;
            dis.set_patch_stride(4)
                .map_err(FeatureError::cv("DIS patch stride"))?;
            dis.set_gradient_descent_iterations(16)
                .map_err(FeatureError::cv("DIS iterations"))?;
            *slot = Some(dis);
        }
        match slot.as_mut() {
            Some(dis) => dis
                .calc(prev, next, &mut out)
                .map_err(FeatureError::cv("DIS calc")),
            None => Err(FeatureError::Input("DIS flow unavailable".into())),
        }
    })?;
    Ok(out)
}

/// The Farneback flow field prev -> next.
fn farneback_field(prev: &Mat, next: &Mat) -> Result<Mat, FeatureError> {
    let mut out = Mat::default();
    video::calc_optical_flow_farneback(prev, next, &mut out, 0.5, 3, 15, 3, 5, 1.2, 0)
        .map_err(FeatureError::cv("Farneback"))?;
    Ok(out)
}

type Points = Vec<[f64; 2]>;

/// [`Flow::SparseLk`]: the grid points LK tracks, and where it takes them.
fn lk_at_grid(prev: &Mat, next: &Mat, src: &[[f64; 2]]) -> Result<(Points, Points), FeatureError> {
    let pts: Vector<core::Point2f> = src
        .iter()
        .map(|p| core::Point2f::new(p[0] as f32, p[1] as f32))
        .collect();
    let (mut moved, mut status, mut err) = (
        Vector::<core::Point2f>::new(),
        Vector::<u8>::new(),
        Mat::default(),
    );
    let criteria =
        core::TermCriteria::new(core::TermCriteria_COUNT + core::TermCriteria_EPS, 30, 0.01)
            .map_err(FeatureError::cv("LK criteria"))?;
    video::calc_optical_flow_pyr_lk(
        prev,
        next,
        &pts,
        &mut moved,
        &mut status,
        &mut err,
        Size::new(LK_WINDOW, LK_WINDOW),
        LK_LEVELS,
        criteria,
        0,
        1e-4,
    )
    .map_err(FeatureError::cv("LK flow"))?;
    let (mut s, mut d) = (Vec::with_capacity(src.len()), Vec::with_capacity(src.len()));
    for ((p, q), ok) in src.iter().zip(moved.iter()).zip(status.iter()) {
        if ok == 1 && q.x.is_finite() && q.y.is_finite() {
            s.push(*p);
            d.push([q.x as f64, q.y as f64]);
        }
    }
    Ok((s, d))
}

/// The grid points and where the flow takes them, prev -> next (points a sparse flow lost
/// are left out of both).
fn grid_correspondences(
    prev: &Mat,
    next: &Mat,
    flow: Flow,
) -> Result<(Points, Points), FeatureError> {
    let src = grid_points();
    let field = match flow {
        Flow::Dis => dis_field(prev, next)?,
        Flow::Farneback => farneback_field(prev, next)?,
        Flow::SparseLk => return lk_at_grid(prev, next, &src),
    };
    let mut dst = Vec::with_capacity(src.len());
    for p in &src {
        let v = field
            .at_2d::<core::Vec2f>(p[1] as i32, p[0] as i32)
            .map_err(FeatureError::cv("flow access"))?;
        dst.push([p[0] + v[0] as f64, p[1] + v[1] as f64]);
    }
    Ok((src, dst))
}

fn check_feature_image(m: &Mat, what: &str) -> Result<(), FeatureError> {
    if m.rows() != SIZE || m.cols() != SIZE || m.typ() != core::CV_8UC1 {
        return Err(FeatureError::Input(format!(
            "{what} frame must be 100x100 8-bit grey, got {}x{} type {}",
            m.cols(),
            m.rows(),
            m.typ()
        )));
    }
    Ok(())
}

/// Pairwise homography prev -> next of two 100x100 grey (mirrored) frames: dense flow sampled
/// on the 17x17 grid, normalised DLT, divided by H11. Row-major 3x3.
pub fn pairwise_homography(
    prev: &Mat,
    next: &Mat,
    opts: &HomographyOptions,
) -> Result<[f64; 9], FeatureError> {
    check_feature_image(prev, "previous")?;
    check_feature_image(next, "next")?;
    let (src, dst) = grid_correspondences(prev, next, opts.flow)?;
    let h = match opts.fit {
        Fit::AllPoints => dlt_homography(&src, &dst)?,
        Fit::Robust => robust_fit(&src, &dst)?,
    };
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = h[(r, c)];
        }
    }
    Ok(out)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let k = v.len() / 2;
    v.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    v[k]
}

/// See [`Fit::Robust`].
fn robust_fit(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Result<Matrix3<f64>, FeatureError> {
    const MIN_INLIERS: usize = 16;
    let mut dx: Vec<f64> = src.iter().zip(dst).map(|(p, q)| q[0] - p[0]).collect();
    let mut dy: Vec<f64> = src.iter().zip(dst).map(|(p, q)| q[1] - p[1]).collect();
    let (mx, my) = (median(&mut dx), median(&mut dy));
    let mut res: Vec<f64> = src
        .iter()
        .zip(dst)
        .map(|(p, q)| (q[0] - p[0] - mx).hypot(q[1] - p[1] - my))
        .collect();
    let thr = (2.0 * median(&mut res.clone())).max(2.0);
    let mut inl: Vec<bool> = res.iter().map(|&r| r < thr).collect();
    let mut h: Option<Matrix3<f64>> = None;
    for _ in 0..5 {
        let (s, d): (Vec<[f64; 2]>, Vec<[f64; 2]>) = src
            .iter()
            .zip(dst)
            .zip(&inl)
            .filter(|(_, &k)| k)
            .map(|((p, q), _)| (*p, *q))
            .unzip();
        if s.len() < MIN_INLIERS {
            break;
        }
        let fit = match dlt_homography(&s, &d) {
            Ok(f) => f,
            Err(_) => break,
        };
        for (r, (p, q)) in res.iter_mut().zip(src.iter().zip(dst)) {
            let m = apply(&fit, *p);
            *r = (m[0] - q[0]).hypot(m[1] - q[1]);
        }
        let mut ri: Vec<f64> = res
            .iter()
            .zip(&inl)
            .filter(|(_, &k)| k)
            .map(|(r, _)| *r)
            .collect();
        let thr = (3.0 * 1.4826 * median(&mut ri)).max(0.3);
        let next: Vec<bool> = res.iter().map(|&r| r < thr).collect();
        h = Some(fit);
        if next == inl {
            break;
        }
        inl = next;
    }
    match h {
        Some(h) => Ok(h),
        None => dlt_homography(src, dst),
    }
}

const IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

/// Per-frame 135-number stacks from the pairwise homographies (`pairs[n - 1]` = motion
/// n -> n+1, row-major): frame t's stack holds motions (t-15 -> t-14) ... (t-1 -> t), oldest
/// first, identity before frame 1, each block column-major.
pub fn stacks_from_pairs(pairs: &[[f64; 9]], frames: usize) -> Vec<Vec<f64>> {
    (1..=frames).map(|t| stack_from_pairs(pairs, t)).collect()
}

/// The stack of frame `t` (1-based) from the pairwise homographies (as [`stacks_from_pairs`]).
pub fn stack_from_pairs(pairs: &[[f64; 9]], t: usize) -> Vec<f64> {
    let t = t as i64;
    let mut s = Vec::with_capacity(135);
    for n in (t - 15)..=(t - 1) {
        let h = if n >= 1 {
            pairs.get(n as usize - 1).unwrap_or(&IDENTITY)
        } else {
            &IDENTITY
        };
        s.extend_from_slice(&[h[0], h[3], h[6], h[1], h[4], h[7], h[2], h[5], h[8]]);
    }
    s
}

fn with_frame<T>(r: Result<T, FeatureError>, frame: usize) -> Result<T, FeatureError> {
    r.map_err(|e| match e {
        FeatureError::OpenCv { context, message } => FeatureError::OpenCv {
            context: format!("frame {frame}: {context}"),
            message,
        },
        FeatureError::Input(m) => FeatureError::Input(format!("frame {frame}: {m}")),
        FeatureError::Degenerate(m) => FeatureError::Degenerate(format!("frame {frame}: {m}")),
        other => other,
    })
}

/// The per-frame stacks of a sequence of 100x100 grey frames (pairs in parallel).
pub fn stacks_from_frames(
    frames: &[Mat],
    opts: &HomographyOptions,
) -> Result<Vec<Vec<f64>>, FeatureError> {
    let pairs: Vec<[f64; 9]> = (1..frames.len())
        .into_par_iter()
        .map(|i| with_frame(pairwise_homography(&frames[i - 1], &frames[i], opts), i + 1))
        .collect::<Result<_, _>>()?;
    Ok(stacks_from_pairs(&pairs, frames.len()))
}

/// The per-frame stacks of a sequence of JPEG frames (decoding and pairs in parallel).
pub fn stacks_from_jpegs(
    jpegs: &[Vec<u8>],
    opts: &HomographyOptions,
) -> Result<Vec<Vec<f64>>, FeatureError> {
    let frames: Vec<Mat> = jpegs
        .par_iter()
        .enumerate()
        .map(|(i, b)| with_frame(grey100_from_jpeg(b), i + 1))
        .collect::<Result<_, _>>()?;
    stacks_from_frames(&frames, opts)
}

/// A video file opened for sequential decoding (OpenCV VideoCapture, FFmpeg backend).
pub struct VideoReader {
    cap: videoio::VideoCapture,
    context: String,
    /// Frames per second the container declares (0 when it declares none).
    pub fps: f64,
    /// Frame count the container declares (an estimate for some containers).
    pub declared_frames: u64,
}

impl VideoReader {
    pub fn open(path: &Path) -> Result<VideoReader, FeatureError> {
        let context = path.display().to_string();
        if !path.is_file() {
            return Err(FeatureError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such video file"),
            });
        }
        let cap = videoio::VideoCapture::from_file(&context, videoio::CAP_FFMPEG)
            .map_err(FeatureError::cv(context.clone()))?;
        if !cap.is_opened().map_err(FeatureError::cv(context.clone()))? {
            return Err(FeatureError::OpenCv {
                context,
                message: "VideoCapture did not open the file".into(),
            });
        }
        let fps = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        let n = cap.get(videoio::CAP_PROP_FRAME_COUNT).unwrap_or(0.0);
        Ok(VideoReader {
            cap,
            context,
            fps: if fps.is_finite() && fps > 0.0 {
                fps
            } else {
                0.0
            },
            declared_frames: if n.is_finite() && n > 0.0 {
                n as u64
            } else {
                0
            },
        })
    }

    /// The next frame (BGR, as decoded), or `None` at the end.
    pub fn next_frame(&mut self) -> Result<Option<Mat>, FeatureError> {
        let mut frame = Mat::default();
        match self.cap.read(&mut frame) {
            Ok(true) if !frame.empty() => Ok(Some(frame)),
            Ok(_) => Ok(None),
            Err(e) => Err(FeatureError::OpenCv {
                context: self.context.clone(),
                message: e.to_string(),
            }),
        }
    }
}

/// The per-frame stacks of a video file (OpenCV VideoCapture, FFmpeg backend). One thread
/// decodes while the caller's thread converts and computes the flow.
pub fn stacks_from_video(
    path: &Path,
    opts: &HomographyOptions,
) -> Result<Vec<Vec<f64>>, FeatureError> {
    let (pairs, n) = pairs_from_video(path, opts)?;
    Ok(stacks_from_pairs(&pairs, n))
}

/// The pairwise homographies of a video file (frame k -> k + 1, row-major, k = 1..n-1) and its
/// frame count n: 9 numbers per frame instead of a stack's 135, from which
/// [`stack_from_pairs`] builds any frame's stack when it is needed.
pub fn pairs_from_video(
    path: &Path,
    opts: &HomographyOptions,
) -> Result<(Vec<[f64; 9]>, usize), FeatureError> {
    let ctx = path.display().to_string();
    let mut reader = VideoReader::open(path)?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Mat, FeatureError>>(8);
    std::thread::scope(|scope| -> Result<(Vec<[f64; 9]>, usize), FeatureError> {
        scope.spawn(move || loop {
            match reader.next_frame() {
                Ok(Some(frame)) => {
                    if tx.send(Ok(frame)).is_err() {
                        break;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    let _ = tx.send(Err(e));
                    break;
                }
            }
        });
        // frames arrive in order; batches of PAIR_BATCH are converted and paired in parallel
        // while the reader thread decodes on, so memory stays at one batch of decoded frames
        let mut pairs = PairStream::new(opts);
        let mut batch: Vec<Mat> = Vec::with_capacity(PAIR_BATCH);
        let mut first = 1usize;
        let convert = |batch: &mut Vec<Mat>,
                       first: usize,
                       pairs: &mut PairStream<'_>|
         -> Result<(), FeatureError> {
            let greys: Vec<Mat> = batch
                .par_iter()
                .enumerate()
                .map(|(i, m)| with_frame(grey100_from_bgr(m), first + i))
                .collect::<Result<_, _>>()?;
            batch.clear();
            greys.into_iter().try_for_each(|g| pairs.push(g))
        };
        for item in rx {
            batch.push(item?);
            if batch.len() == PAIR_BATCH {
                convert(&mut batch, first, &mut pairs)?;
                first += PAIR_BATCH;
            }
        }
        if !batch.is_empty() {
            convert(&mut batch, first, &mut pairs)?;
        }
        let (pairs, n) = pairs.finish()?;
        if n == 0 {
            return Err(FeatureError::OpenCv {
                context: ctx.clone(),
                message: "no frame could be decoded".into(),
            });
        }
        Ok((pairs, n))
    })
}

/// Frames per parallel batch of [`PairStream`] (and of the video's grey conversion).
pub const PAIR_BATCH: usize = 16;

/// Pairwise homographies of 100x100 grey frames handed over one at a time, in order: each
/// batch of [`PAIR_BATCH`] frames is paired in parallel (with the last frame of the batch
/// before), so memory holds one batch of frames and 9 numbers per frame, whatever the length.
/// A pair's homography depends on its two frames only, so the result is that of
/// [`stacks_from_frames`] on the whole sequence.
pub struct PairStream<'o> {
    opts: &'o HomographyOptions,
    prev: Option<Mat>,
    batch: Vec<Mat>,
    pairs: Vec<[f64; 9]>,
    frames: usize,
}

impl<'o> PairStream<'o> {
    pub fn new(opts: &'o HomographyOptions) -> Self {
        PairStream {
            opts,
            prev: None,
            batch: Vec::with_capacity(PAIR_BATCH),
            pairs: Vec::new(),
            frames: 0,
        }
    }

    /// The next frame.
    pub fn push(&mut self, grey: Mat) -> Result<(), FeatureError> {
        self.frames += 1;
        self.batch.push(grey);
        if self.batch.len() == PAIR_BATCH {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), FeatureError> {
        // frame number (1-based) of chain[0]
        let base = self.frames - self.batch.len() + usize::from(self.prev.is_none());
        let mut chain: Vec<&Mat> = Vec::with_capacity(self.batch.len() + 1);
        if let Some(p) = self.prev.as_ref() {
            chain.push(p);
        }
        chain.extend(self.batch.iter());
        let opts = self.opts;
        // a pair is named by its later frame
        let new: Vec<[f64; 9]> = (1..chain.len())
            .into_par_iter()
            .map(|k| with_frame(pairwise_homography(chain[k - 1], chain[k], opts), base + k))
            .collect::<Result<_, _>>()?;
        self.pairs.extend(new);
        self.prev = self.batch.pop();
        self.batch.clear();
        Ok(())
    }

    /// The pairs (frame k -> k + 1, k = 1..n-1) and the frame count n.
    pub fn finish(mut self) -> Result<(Vec<[f64; 9]>, usize), FeatureError> {
        if !self.batch.is_empty() {
            self.flush()?;
        }
        Ok((self.pairs, self.frames))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_is_17_by_17_at_matlab_10_to_90() {
        let g = grid_points();
        assert_eq!(g.len(), 289);
        assert_eq!(g[0], [9.0, 9.0]);
        assert_eq!(g[1], [14.0, 9.0]);
        assert_eq!(g[288], [89.0, 89.0]);
    }

    #[test]
    fn stacks_are_oldest_first_column_major() {
        let pairs: Vec<[f64; 9]> = (1..=20)
            .map(|n| [1.0, 0.0, n as f64, 0.5, 1.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        let s = stacks_from_pairs(&pairs, 21);
        assert_eq!(s.len(), 21);
        assert!(s[0].chunks(9).all(|b| b == IDENTITY));
        // frame 2: 14 identities then motion 1 -> 2, column-major (H21 second, H13 seventh)
        assert_eq!(&s[1][126..], &[1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
        assert_eq!(s[20][6], 6.0); // frame 21: oldest block is motion 6 -> 7
        assert_eq!(s[20][126 + 6], 20.0);
    }

    #[test]
    fn jpeg_size_and_reduced_flag() {
        let img =
            Mat::new_rows_cols_with_default(1080, 1920, core::CV_8UC3, core::Scalar::all(90.0))
                .unwrap();
        let mut buf = Vector::<u8>::new();
        imgcodecs::imencode(".jpg", &img, &mut buf, &Vector::new()).unwrap();
        let b = buf.to_vec();
        assert_eq!(jpeg_size(&b), Some((1920, 1080)));
        assert_eq!(reduced_grey_flag(&b), imgcodecs::IMREAD_REDUCED_GRAYSCALE_8);
        let g = grey100_from_jpeg(&b).unwrap();
        assert_eq!((g.rows(), g.cols(), g.typ()), (100, 100, core::CV_8UC1));
        let small =
            Mat::new_rows_cols_with_default(227, 227, core::CV_8UC3, core::Scalar::all(90.0))
                .unwrap();
        let mut buf = Vector::<u8>::new();
        imgcodecs::imencode(".jpg", &small, &mut buf, &Vector::new()).unwrap();
        assert_eq!(
            reduced_grey_flag(&buf.to_vec()),
            imgcodecs::IMREAD_REDUCED_GRAYSCALE_2
        );
        assert!(grey100_from_jpeg(b"not a jpeg").is_err());
    }

    #[test]
    fn a_shifted_texture_gives_the_translation() {
        // smooth texture, shifted by (+1.5, -0.75) px in the 100x100 feature image
        let mut a =
            Mat::new_rows_cols_with_default(100, 100, core::CV_8UC1, core::Scalar::all(0.0))
                .unwrap();
        let mut b = a.clone();
        let tex = |x: f64, y: f64| {
            128.0 + 50.0 * (x * 0.31).sin() * (y * 0.23).cos() + 40.0 * ((x + 2.0 * y) * 0.13).sin()
        };
        for y in 0..100 {
            for x in 0..100 {
                *a.at_2d_mut::<u8>(y, x).unwrap() = tex(x as f64, y as f64) as u8;
                *b.at_2d_mut::<u8>(y, x).unwrap() = tex(x as f64 - 1.5, y as f64 + 0.75) as u8;
            }
        }
        for (flow, fit) in [
            (Flow::Dis, Fit::Robust),
            (Flow::Farneback, Fit::Robust),
            (Flow::Dis, Fit::AllPoints),
            (Flow::SparseLk, Fit::Robust),
        ] {
            let h = pairwise_homography(&a, &b, &HomographyOptions { flow, fit }).unwrap();
            assert!(
                (h[2] - 1.5).abs() < 0.25 && (h[5] + 0.75).abs() < 0.25,
                "{flow:?}: {h:?}"
            );
        }
    }

    #[test]
    fn frames_paired_as_they_come_equal_the_whole_sequence() {
        // 37 frames of a texture drifting by a varying amount: batches of 16, 16 and 5
        let tex = |x: f64, y: f64| {
            128.0 + 50.0 * (x * 0.31).sin() * (y * 0.23).cos() + 40.0 * ((x + 2.0 * y) * 0.13).sin()
        };
        let frames: Vec<Mat> = (0..37)
            .map(|t| {
                let (dx, dy) = (
                    0.4 * t as f64 + (t as f64 * 0.7).sin(),
                    0.2 * (t as f64 * 0.3).cos(),
                );
                let mut m = Mat::new_rows_cols_with_default(
                    100,
                    100,
                    core::CV_8UC1,
                    core::Scalar::all(0.0),
                )
                .unwrap();
                for y in 0..100 {
                    for x in 0..100 {
                        *m.at_2d_mut::<u8>(y, x).unwrap() = tex(x as f64 - dx, y as f64 - dy) as u8;
                    }
                }
                m
            })
            .collect();
        let opts = HomographyOptions::default();
        let whole = stacks_from_frames(&frames, &opts).unwrap();
        let mut stream = PairStream::new(&opts);
        for f in &frames {
            stream.push(f.clone()).unwrap();
        }
        let (pairs, n) = stream.finish().unwrap();
        assert_eq!((pairs.len(), n), (36, 37));
        for t in 1..=n {
            assert_eq!(stack_from_pairs(&pairs, t), whole[t - 1], "frame {t}");
        }
        assert_eq!(PairStream::new(&opts).finish().unwrap(), (Vec::new(), 0));
    }
}
