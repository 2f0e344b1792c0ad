//! The motion model's statistics and invariants.

use super::*;
use crate::body::pose_body;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn motion_is_smooth_and_people_stay_apart() {
    for act in Activity::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sc = Scenario::new(&mut rng, act, 1.0, 30.0, true);
        let mut prev: Option<crate::body::Body> = None;
        for n in 0..900 {
            let t = n as f64 / 30.0;
            let [pw, pi] = sc.sample(t);
            let bw = pose_body(&sc.wearer, &pw);
            let bi = pose_body(&sc.interactee, &pi);
            let d = (bw.spine_base - bi.spine_base).norm();
            assert!(d > 0.8, "{act:?} too close {d} at {t}");
            if let Some(p) = &prev {
                // no joint moves more than 25 cm in a frame (7.5 m/s), except the arms
                // (an overhand throw swings the elbow at ~8 m/s and the finger tips at ~15)
                for (j, (a, b)) in p.kinect25().iter().zip(bw.kinect25().iter()).enumerate() {
                    let d = you2me_core::skeleton::dist(*a, *b);
                    let hand = matches!(j, 5..=7 | 9..=11 | 21..=24);
                    let limit = if hand { 0.5 } else { 0.25 };
                    assert!(d < limit, "{act:?} joint {j} moved {d} m at {t}");
                }
            }
            prev = Some(bw);
        }
    }
}
