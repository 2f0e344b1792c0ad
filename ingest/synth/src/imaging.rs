//! What the chest camera's own imaging does to a rendered frame: auto-exposure that drifts
//! and motion blur from the wearer's turns during the shutter time. Both change the
//! homographies the extractor finds and the scene feature, as a GoPro's do.

use crate::camera::{CameraPose, Intrinsics};
use crate::sim::stream;
use nalgebra::Vector3;
use opencv::core::{self, Mat, Point2i, Scalar};
use opencv::imgproc;
use opencv::prelude::*;
use rand::Rng;
use serde::Serialize;
use std::f64::consts::TAU;

/// The camera's imaging model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Imaging {
    /// Standard deviation of the natural log of the exposure gain (0 = constant exposure).
    /// It drifts over seconds, as auto-exposure does while the view changes.
    pub exposure_sd: f64,
    /// Fraction of the frame interval the shutter is open (0 = no motion blur): 0.5 is
    /// 1/60 s at 30 fps, an indoor GoPro's.
    pub shutter: f64,
}

impl Default for Imaging {
    fn default() -> Self {
        Imaging {
            exposure_sd: 0.15,
            shutter: 0.5,
        }
    }
}

impl Imaging {
    pub fn is_valid(&self) -> bool {
        self.exposure_sd.is_finite()
            && (0.0..=1.0).contains(&self.exposure_sd)
            && self.shutter.is_finite()
            && (0.0..=1.0).contains(&self.shutter)
    }
}

/// One sequence's exposure gain over time: exp of a sum of three slow sinusoids (periods
/// 3-15 s) whose standard deviation over time is `exposure_sd`.
pub struct ExposureDrift {
    sd: f64,
    terms: [(f64, f64, f64); 3],
}

/// Random stream of the exposure drift (see `sim::stream`; 1-5 are the simulation's).
const EXPOSURE_STREAM: u64 = 6;

impl ExposureDrift {
    pub fn new(seq_seed: u64, imaging: &Imaging) -> ExposureDrift {
        let mut rng = stream(seq_seed, EXPOSURE_STREAM);
        let mut terms = [(0.0, 0.0, 0.0); 3];
        for t in terms.iter_mut() {
            let period: f64 = rng.random_range(3.0..15.0);
            *t = (
                rng.random_range(0.5..1.0),
                TAU / period,
                rng.random_range(0.0..TAU),
            );
        }
        // sum of a_k sin(...) has variance sum a_k^2 / 2: scale it to 1
        let norm = (terms.iter().map(|t| t.0 * t.0).sum::<f64>() / 2.0).sqrt();
        for t in terms.iter_mut() {
            t.0 /= norm;
        }
        ExposureDrift {
            sd: imaging.exposure_sd,
            terms,
        }
    }

    /// The gain at video time `t` seconds.
    pub fn gain(&self, t: f64) -> f64 {
        let s: f64 = self
            .terms
            .iter()
            .map(|(a, w, p)| a * (w * t + p).sin())
            .sum();
        (self.sd * s).exp()
    }
}

/// The image motion of the frame centre while the shutter is open: the centre of `cur`
/// seen from `prev` (pixels, from the rotation alone; the chest's translation moves the
/// near walls little within a frame), times `shutter`.
pub fn blur_vector(
    intr: &Intrinsics,
    prev: &CameraPose,
    cur: &CameraPose,
    shutter: f64,
) -> [f64; 2] {
    let ray_world = cur.r_wc * Vector3::new(0.0, 0.0, 1.0);
    let in_prev = prev.r_wc.transpose() * ray_world;
    if in_prev.z <= 1e-6 {
        return [0.0, 0.0];
    }
    let u = intr.cx + intr.fx * in_prev.x / in_prev.z;
    let v = intr.cy + intr.fy * in_prev.y / in_prev.z;
    [shutter * (intr.cx - u), shutter * (intr.cy - v)]
}

/// Blur `img` along `blur` (a line kernel of that length, centred) and scale it by `gain`
/// (saturating at 255, as a sensor clips).
pub fn apply(img: &Mat, gain: f64, blur: [f64; 2]) -> opencv::Result<Mat> {
    let len = blur[0].hypot(blur[1]);
    let blurred = if len >= 0.5 {
        let half = (len / 2.0).ceil() as i32;
        let side = 2 * half + 1;
        let mut k = Mat::new_rows_cols_with_default(side, side, core::CV_32F, Scalar::all(0.0))?;
        // samples along the segment, each splatted bilinearly into the kernel
        let n = (4.0 * len).ceil() as usize + 1;
        for i in 0..n {
            let s = i as f64 / (n - 1) as f64 - 0.5;
            let (x, y) = (half as f64 + s * blur[0], half as f64 + s * blur[1]);
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = (x - x0, y - y0);
            for (dx, dy, w) in [
                (0, 0, (1.0 - fx) * (1.0 - fy)),
                (1, 0, fx * (1.0 - fy)),
                (0, 1, (1.0 - fx) * fy),
                (1, 1, fx * fy),
            ] {
                let (cx, cy) = (x0 as i32 + dx, y0 as i32 + dy);
                if (0..side).contains(&cx) && (0..side).contains(&cy) {
                    *k.at_2d_mut::<f32>(cy, cx)? += w as f32;
                }
            }
        }
        let total = core::sum_elems(&k)?[0];
        let mut kn = Mat::default();
        k.convert_to(&mut kn, core::CV_32F, 1.0 / total, 0.0)?;
        let mut out = Mat::default();
        imgproc::filter_2d(
            img,
            &mut out,
            -1,
            &kn,
            Point2i::new(-1, -1),
            0.0,
            core::BORDER_REFLECT,
        )?;
        out
    } else {
        img.try_clone()?
    };
    let mut out = Mat::default();
    blurred.convert_to(&mut out, core::CV_8UC3, gain, 0.0)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drift_has_the_configured_spread_and_is_reproducible() {
        let im = Imaging::default();
        let a = ExposureDrift::new(5, &im);
        let logs: Vec<f64> = (0..30 * 600)
            .map(|n| a.gain(n as f64 / 30.0).ln())
            .collect();
        let mean = logs.iter().sum::<f64>() / logs.len() as f64;
        let sd = (logs.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / logs.len() as f64).sqrt();
        assert!((sd - im.exposure_sd).abs() < 0.03, "sd {sd}");
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert_eq!(a.gain(1.3), ExposureDrift::new(5, &im).gain(1.3));
        assert_ne!(a.gain(1.3), ExposureDrift::new(6, &im).gain(1.3));
        let flat = ExposureDrift::new(
            5,
            &Imaging {
                exposure_sd: 0.0,
                shutter: 0.5,
            },
        );
        assert_eq!(flat.gain(2.0), 1.0);
    }

    #[test]
    fn a_yaw_blurs_along_x_by_the_shutter_share_of_the_motion() {
        let intr = Intrinsics::chest(227);
        let prev = CameraPose {
            origin: Vector3::zeros(),
            r_wc: nalgebra::Matrix3::identity(),
        };
        // turn 2 deg about the camera's y (down) axis
        let a = 2f64.to_radians();
        let cur = CameraPose {
            origin: Vector3::zeros(),
            r_wc: nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), a).into_inner(),
        };
        let b = blur_vector(&intr, &prev, &cur, 0.5);
        let expect = 0.5 * intr.fx * a.tan();
        assert!((b[0].abs() - expect).abs() < 1e-9, "{b:?} vs {expect}");
        assert!(b[1].abs() < 1e-9);
        assert_eq!(blur_vector(&intr, &prev, &prev, 0.5), [0.0, 0.0]);
    }

    #[test]
    fn blur_spreads_an_edge_and_gain_scales() {
        let mut img =
            Mat::new_rows_cols_with_default(20, 20, core::CV_8UC3, Scalar::all(0.0)).unwrap();
        for y in 0..20 {
            for x in 10..20 {
                *img.at_2d_mut::<core::Vec3b>(y, x).unwrap() = core::Vec3b::from([200, 200, 200]);
            }
        }
        let sharp = apply(&img, 1.0, [0.0, 0.0]).unwrap();
        assert_eq!(sharp.at_2d::<core::Vec3b>(5, 9).unwrap()[0], 0);
        let blurred = apply(&img, 1.0, [6.0, 0.0]).unwrap();
        let row: Vec<u8> = (0..20)
            .map(|x| blurred.at_2d::<core::Vec3b>(5, x).unwrap()[0])
            .collect();
        assert!(row[8] > 0 && row[8] < 200 && row[11] < 200, "{row:?}");
        assert_eq!(row[2], 0);
        assert_eq!(row[17], 200);
        // a vertical blur leaves a vertical edge as it is
        let vertical = apply(&img, 1.0, [0.0, 6.0]).unwrap();
        assert_eq!(vertical.at_2d::<core::Vec3b>(5, 9).unwrap()[0], 0);
        let bright = apply(&img, 1.5, [0.0, 0.0]).unwrap();
        assert_eq!(bright.at_2d::<core::Vec3b>(5, 15).unwrap()[0], 255);
        let dim = apply(&img, 0.5, [0.0, 0.0]).unwrap();
        assert_eq!(dim.at_2d::<core::Vec3b>(5, 15).unwrap()[0], 100);
    }
}
