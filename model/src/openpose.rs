//! The OpenPose o_t as the paper feeds it: one frame's 25 BODY_25 keypoints as 50 numbers
//! (x, y in image fractions), (0, 0) for a missed joint. Shared by the input assembly
//! (`features`) and the lifter (`lift`).

/// Numbers per frame of the OpenPose o_t.
pub const OPENPOSE_DIM: usize = 50;

/// Keypoint `k` of one frame's OpenPose o_t row, if detected ((0, 0) marks a missed joint).
pub(crate) fn keypoint(row: &[f64], k: usize) -> Option<[f64; 2]> {
    let (x, y) = (*row.get(2 * k)?, *row.get(2 * k + 1)?);
    (x.is_finite() && y.is_finite() && (x != 0.0 || y != 0.0)).then_some([x, y])
}
