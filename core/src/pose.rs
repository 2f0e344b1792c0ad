//! Poses that carry their coordinate convention in their type.
//!
//! The same 25 or 19 points mean different things in different conventions, and mixing them
//! up gives plausible numbers that are wrong (a pose scored in the wrong frame, a frame change
//! applied twice). So a pose is a [`Joints<C>`], tagged with one of:
//!
//! * [`Released`]: as the release stores it. Kinect: y up, shoulder width 0.1, `SpineBase` at
//!   (0.5, 0.5, 0.5); Panoptic: centimetres, y down.
//! * [`Upright`]: released, with a Panoptic pose turned by pi about x so that +y is up (a
//!   rotation, not a mirror); Kinect poses are already upright. The official script scores
//!   in this convention.
//! * [`PersonCentric`]: the paper's frame of the wearer (see [`crate::frame`]): axes
//!   forward, left, up, origin at the chest stand-in, one unit per shoulder width. Every
//!   method predicts in it.
//!
//! The conversions between them ([`crate::frame::BodyFrame`],
//! [`crate::frame::person_centric_to_released`], [`Joints::<Released>::upright`]) take and
//! return these types, so converting twice, or not at all, does not compile. Reading a
//! pose's points (`pose[j]`, `pose.iter()`) works on any convention through `Deref` (and
//! `DerefMut` moves points within their convention); code
//! that means one convention names it in its signature.

use crate::sequence::Capture;
use std::fmt;
use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

/// The coordinate conventions a [`Joints`] can be in (the marker types of this module).
pub trait Convention {
    /// The name used in messages.
    const NAME: &'static str;
}

/// As the release stores it (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Released {}
/// Released, with +y up for both captures (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Upright {}
/// The paper's person-centric frame of the wearer (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PersonCentric {}

impl Convention for Released {
    const NAME: &'static str = "released";
}
impl Convention for Upright {
    const NAME: &'static str = "upright";
}
impl Convention for PersonCentric {
    const NAME: &'static str = "person-centric";
}

/// One pose: a position per joint, in the order of its [`crate::JointSet`], in convention `C`.
pub struct Joints<C> {
    points: Vec<[f64; 3]>,
    convention: PhantomData<C>,
}

/// A pose as released.
pub type ReleasedPose = Joints<Released>;
/// A released pose with +y up.
pub type UprightPose = Joints<Upright>;
/// A pose in the wearer's person-centric frame.
pub type PersonCentricPose = Joints<PersonCentric>;

impl<C> Joints<C> {
    /// Declares `points` to be in convention `C`: the one place a bare point list gets a
    /// meaning, so it belongs where the points are read or computed.
    pub fn new(points: Vec<[f64; 3]>) -> Self {
        Joints {
            points,
            convention: PhantomData,
        }
    }

    /// A pose of `joints` points, every coordinate NaN (a frame without a value).
    pub fn missing(joints: usize) -> Self {
        Joints::new(vec![[f64::NAN; 3]; joints])
    }

    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    pub fn into_points(self) -> Vec<[f64; 3]> {
        self.points
    }

    /// The same points with every point mapped by `f`, in the same convention (a translation,
    /// a scale, noise).
    pub fn map_points(&self, f: impl FnMut(&[f64; 3]) -> [f64; 3]) -> Self {
        Joints::new(self.points.iter().map(f).collect())
    }
}

/// A Panoptic point with +y up: half a turn about x, `(x, y, z) -> (x, -y, -z)`. Negating y
/// alone would mirror the body (its left and right swap relative to its front).
#[inline]
pub fn panoptic_upright(p: [f64; 3]) -> [f64; 3] {
    [p[0], -p[1], -p[2]]
}

impl Joints<Released> {
    /// This pose with +y up: a Panoptic pose through [`panoptic_upright`], a Kinect pose
    /// unchanged.
    pub fn upright(&self, capture: Capture) -> UprightPose {
        match capture {
            Capture::Kinect => Joints::new(self.points.clone()),
            Capture::Panoptic => self.points.iter().map(|&p| panoptic_upright(p)).collect(),
        }
    }
}

impl<C> Deref for Joints<C> {
    type Target = [[f64; 3]];
    fn deref(&self) -> &[[f64; 3]] {
        &self.points
    }
}

impl<C> AsRef<[[f64; 3]]> for Joints<C> {
    fn as_ref(&self) -> &[[f64; 3]] {
        &self.points
    }
}

impl<C> DerefMut for Joints<C> {
    fn deref_mut(&mut self) -> &mut [[f64; 3]] {
        &mut self.points
    }
}

impl<'a, C> IntoIterator for &'a Joints<C> {
    type Item = &'a [f64; 3];
    type IntoIter = std::slice::Iter<'a, [f64; 3]>;
    fn into_iter(self) -> Self::IntoIter {
        self.points.iter()
    }
}

/// Collecting points into a `Joints<C>` declares them to be in `C`, as [`Joints::new`] does.
impl<C> FromIterator<[f64; 3]> for Joints<C> {
    fn from_iter<I: IntoIterator<Item = [f64; 3]>>(iter: I) -> Self {
        Joints::new(iter.into_iter().collect())
    }
}

impl<C> Clone for Joints<C> {
    fn clone(&self) -> Self {
        Joints::new(self.points.clone())
    }
}

impl<C> PartialEq for Joints<C> {
    fn eq(&self, other: &Self) -> bool {
        self.points == other.points
    }
}

impl<C: Convention> fmt::Debug for Joints<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", C::NAME)?;
        f.debug_list().entries(&self.points).finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_turns_panoptic_about_x_and_keeps_kinect() {
        let p = ReleasedPose::new(vec![[1.0, 2.0, 3.0], [-4.0, -5.0, 6.0]]);
        assert_eq!(p.upright(Capture::Kinect).points(), p.points());
        let up = p.upright(Capture::Panoptic);
        assert_eq!(up.points(), &[[1.0, -2.0, -3.0], [-4.0, 5.0, -6.0]]);
        // A rotation keeps distances and handedness (det +1), unlike a mirror.
        let (a, b) = (up[0], up[1]);
        let d = |u: [f64; 3], v: [f64; 3]| (0..3).map(|k| (u[k] - v[k]).powi(2)).sum::<f64>();
        assert_eq!(d(a, b), d(p[0], p[1]));
    }

    #[test]
    fn debug_names_the_convention() {
        let p = PersonCentricPose::new(vec![[0.0, 1.0, 2.0]]);
        assert_eq!(format!("{p:?}"), "person-centric[[0.0, 1.0, 2.0]]");
        assert!(ReleasedPose::missing(2)
            .iter()
            .all(|q| q.iter().all(|v| v.is_nan())));
    }
}
