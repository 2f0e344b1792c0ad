//! Reading back numbers that may be NaN.
//!
//! `serde_json` writes a non-finite f64 as `null` and refuses `null` for an `f64` when
//! reading, so a pose with a missing joint or an error series with a NaN frame could be
//! written to `extras.json` but not read again. These readers map `null` back to NaN.

use serde::{Deserialize, Deserializer};
use you2me_core::Pose;

fn nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn to_pose(p: Vec<[Option<f64>; 3]>) -> Pose {
    p.into_iter()
        .map(|[x, y, z]| [nan(x), nan(y), nan(z)])
        .collect()
}

pub fn pose<'de, D: Deserializer<'de>>(d: D) -> Result<Pose, D::Error> {
    Ok(to_pose(Vec::<[Option<f64>; 3]>::deserialize(d)?))
}

pub fn named_poses<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(String, Pose)>, D::Error> {
    let v = Vec::<(String, Vec<[Option<f64>; 3]>)>::deserialize(d)?;
    Ok(v.into_iter().map(|(name, p)| (name, to_pose(p))).collect())
}

pub fn series<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(nan)
        .collect())
}

pub fn named_series<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(String, Vec<f64>)>, D::Error> {
    let v = Vec::<(String, Vec<Option<f64>>)>::deserialize(d)?;
    Ok(v.into_iter()
        .map(|(name, s)| (name, s.into_iter().map(nan).collect()))
        .collect())
}
