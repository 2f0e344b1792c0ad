//! Recovered homographies against the synthetic generator's shipped (true) ones.

mod common;

use common::{generate, numbers, percentile, seq_dir};
use nalgebra::Matrix3;
use you2me_features::{dlt::apply, grid_points, stacks_from_jpegs, Fit, Flow, HomographyOptions};

fn col_major(b: &[f64]) -> Matrix3<f64> {
    Matrix3::new(b[0], b[3], b[6], b[1], b[4], b[7], b[2], b[5], b[8])
}

/// Median over the grid of |H_est p - H_true p| (pixels of the 100x100 feature image).
fn grid_err(est: &Matrix3<f64>, truth: &Matrix3<f64>) -> f64 {
    let e: Vec<f64> = grid_points()
        .iter()
        .map(|&p| {
            let (a, b) = (apply(est, p), apply(truth, p));
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        })
        .collect();
    percentile(&e, 0.5)
}

#[test]
fn recovered_homographies_match_the_shipped_ones() {
    let dir = tempfile::tempdir().unwrap();
    let frames = 60;
    let truth = generate(dir.path(), frames, false);
    let mirror = Matrix3::new(-1.0, 0.0, 99.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    for (flow, fit) in [
        (Flow::Dis, Fit::Robust),
        (Flow::Farneback, Fit::Robust),
        (Flow::Dis, Fit::AllPoints),
        (Flow::SparseLk, Fit::Robust),
    ] {
        let opts = HomographyOptions { flow, fit };
        let (mut errs, mut motion, mut unmirrored, mut stack_errs) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for seq in truth["sequences"].as_array().unwrap() {
            let d = seq_dir(dir.path(), seq);
            let jpegs: Vec<Vec<u8>> = (1..=frames)
                .map(|n| std::fs::read(d.join(format!("synchronized/frames/imxx{n}.jpg"))).unwrap())
                .collect();
            let stacks = stacks_from_jpegs(&jpegs, &opts).unwrap();
            assert_eq!(stacks.len(), frames);
            for t in 2..=frames {
                let shipped = numbers(&d.join(format!("features/homography/h{}.txt", t - 2)));
                let true_h = match shipped.len() {
                    135 => col_major(&shipped[126..]),
                    9 => Matrix3::from_row_slice(&shipped),
                    n => panic!("{n} numbers"),
                };
                let est = col_major(&stacks[t - 1][126..]);
                errs.push(grid_err(&est, &true_h));
                motion.push(grid_err(&Matrix3::identity(), &true_h));
                // the other mirror convention: the estimate re-expressed in unmirrored pixels
                unmirrored.push(grid_err(&(mirror * est * mirror), &true_h));
                if shipped.len() == 135 {
                    // the whole stack: every block against the shipped block
                    let worst = (0..15)
                        .map(|b| {
                            grid_err(
                                &col_major(&stacks[t - 1][9 * b..9 * b + 9]),
                                &col_major(&shipped[9 * b..9 * b + 9]),
                            )
                        })
                        .fold(0.0, f64::max);
                    stack_errs.push(worst);
                }
            }
        }
        let frac = errs.iter().filter(|&&e| e < 0.5).count() as f64 / errs.len() as f64;
        eprintln!(
            "{flow:?} {fit:?}: {} pairs; median grid error per pair: median {:.3} px, p90 {:.3} px, max {:.3} px, {:.1} % below 0.5 px; true motion median {:.3} px; other mirror convention median {:.3} px; worst block of Kinect stacks: median {:.3} px",
            errs.len(),
            percentile(&errs, 0.5),
            percentile(&errs, 0.9),
            percentile(&errs, 1.0),
            100.0 * frac,
            percentile(&motion, 0.5),
            percentile(&unmirrored, 0.5),
            percentile(&stack_errs, 0.5),
        );
        if fit == Fit::AllPoints {
            // the official all-point fit follows the arms and the interactee: reported only
            continue;
        }
        assert!(percentile(&errs, 0.5) < 0.5, "{flow:?}");
        assert!(frac > 0.75, "{flow:?}: only {frac} of pairs below 0.5 px");
        assert!(
            percentile(&unmirrored, 0.5) > 2.0 * percentile(&errs, 0.5),
            "the mirror convention does not discriminate"
        );
    }
}
