//! Internal checks: the incremental inference step against the training forward pass.

use crate::features::{assemble, openpose_rows, InputSpec, Standardiser, M_DIM, OPENPOSE_DIM};
use crate::head::Targets;
use crate::infer::{Decoded, InferNet, Init};
use crate::net::{Batch, Head, Net, NetShape};
use crate::synthetic::{sequence, SynthOptions};
use crate::OtInput;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn spec_for(seq: &you2me_core::format::SequenceData, scene_dim: usize) -> InputSpec {
    let m_norm = Standardiser::fit(seq.homography.iter().map(|h| h.as_slice()), M_DIM);
    let rows = openpose_rows(seq).unwrap();
    let o_norm = Some(Standardiser::fit(
        rows.iter().map(|r| r.as_slice()),
        OPENPOSE_DIM,
    ));
    let s_norm = (scene_dim > 0).then(|| {
        let r: Vec<Vec<f64>> = seq
            .scene
            .as_ref()
            .unwrap()
            .iter()
            .map(|r| r.iter().map(|&v| v as f64).collect())
            .collect();
        Standardiser::fit(r.iter().map(|x| x.as_slice()), scene_dim)
    });
    InputSpec {
        use_ot: true,
        ot_input: OtInput::Openpose,
        ot_dim: OPENPOSE_DIM,
        scene_dim,
        scene_extractor: Some("synthetic".into()),
        m_norm,
        o_norm,
        s_norm,
        still_ot: vec![0.0; OPENPOSE_DIM],
        lifter: None,
        ot_frame: None,
    }
}

/// Teacher-forced outputs of the candle training graph and of the incremental decoder agree
/// for every head, with and without x_t (running batch-norm statistics included).
#[test]
fn incremental_step_matches_the_training_forward() {
    let seq = sequence(&SynthOptions::new("check", 40, 3));
    let n = seq.frames();
    for (head, scene_dim) in [
        (Head::Classify { k: 7 }, 64usize),
        (Head::Classify { k: 5 }, 0),
        (Head::Regress { dim: 75 }, 64),
    ] {
        let spec = spec_for(&seq, scene_dim);
        let rows = openpose_rows(&seq).unwrap();
        let inputs = assemble(&spec, &seq, Some(&rows)).unwrap();
        let shape = NetShape {
            static_dim: spec.static_dim(),
            scene_dim,
            embed: 6,
            hidden: 9,
            head,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut net = Net::init(shape, 1e-5, &mut rng).unwrap();
        if scene_dim > 0 {
            // non-trivial running statistics
            net.bn_mean = (0..6).map(|i| 0.1 * i as f32 - 0.2).collect();
            net.bn_var = (0..6).map(|i| 0.5 + 0.3 * i as f32).collect();
        }
        let dev = Device::Cpu;
        let (prev_t, forced) = match head {
            Head::Classify { k } => {
                let ids: Vec<u32> = (0..n as u32).map(|t| (t * 3 + 1) % k as u32).collect();
                // previous-frame input of frame t is ids[t-1]; frame 0 gets the init cluster 2
                let mut prev = vec![2u32];
                prev.extend_from_slice(&ids[..n - 1]);
                (
                    Tensor::from_vec(prev, n, &dev).unwrap(),
                    Decoded::Clusters(ids),
                )
            }
            Head::Regress { dim } => {
                let c: Vec<f32> = (0..n * dim)
                    .map(|i| ((i % 13) as f32 - 6.0) * 0.1)
                    .collect();
                let mut prev = vec![0.25f32; dim];
                prev.extend_from_slice(&c[..(n - 1) * dim]);
                (
                    Tensor::from_vec(prev, (n, dim), &dev).unwrap(),
                    Decoded::Coords(c),
                )
            }
        };
        let batch = Batch {
            t: n,
            b: 1,
            stat: std::sync::Arc::new(inputs.stat.clone()),
            scene: (scene_dim > 0)
                .then(|| Tensor::from_slice(&inputs.scene, (n, scene_dim), &dev).unwrap()),
            prev: prev_t,
            target: Targets::Clusters(vec![0; n]),
            mask: vec![1.0; n],
            count: n as f64,
        };
        let (h, _) = net.hidden(&batch, false).unwrap();
        let want = net
            .outputs(&h)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let inf = InferNet::new(&net).unwrap();
        let pre = inf.precompute(&inputs).unwrap();
        let init = match head {
            Head::Classify { .. } => Init::Cluster(2),
            Head::Regress { dim } => Init::Coords(vec![0.25; dim]),
        };
        let (_, got) = inf.decode(&pre, n, &init, Some(&forced));
        assert_eq!(got.len(), want.len());
        let worst = got
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(!inf.is_half(), "small networks decode in f32");
        assert!(
            worst < 1e-4,
            "{head:?} scene {scene_dim}: incremental and batch outputs differ by {worst}"
        );
        // half-precision weights (what large networks use) stay close
        let (_, got_h) =
            InferNet::with_precision(&net, true)
                .unwrap()
                .decode(&pre, n, &init, Some(&forced));
        let worst_h = got_h
            .iter()
            .zip(&want)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst_h < 5e-3,
            "{head:?} scene {scene_dim}: half-precision decoding differs by {worst_h}"
        );
        // free-running decoding feeds back its own argmax: the first frame agrees with the
        // forced run (same init), and the output has one cluster per frame
        let (free, _) = inf.decode(&pre, n, &init, None);
        match free {
            Decoded::Clusters(c) => {
                assert_eq!(c.len(), n);
                let k = want.len() / n;
                let first = (0..k).fold(0, |b, i| if want[i] > want[b] { i } else { b });
                assert_eq!(c[0] as usize, first);
            }
            Decoded::Coords(c) => {
                assert_eq!(c.len(), want.len());
                assert!(c[..75]
                    .iter()
                    .zip(&want[..75])
                    .all(|(a, b)| (a - b).abs() < 1e-4));
            }
            Decoded::Probabilities(_) => panic!("{head:?}: probabilities without expected_pose"),
        }
    }
}

/// A synthetic sequence's assembled inputs (without a scene feature) and its frame count, and
/// a tiny untrained network of `head` over them drawn from `seed`.
fn tiny_decoder(name: &str, head: Head, seed: u64) -> (crate::Inputs, usize, Net) {
    let seq = sequence(&SynthOptions::new(name, 60, 4));
    let spec = spec_for(&seq, 0);
    let rows = openpose_rows(&seq).unwrap();
    let inputs = assemble(&spec, &seq, Some(&rows)).unwrap();
    let shape = NetShape {
        static_dim: spec.static_dim(),
        scene_dim: 0,
        embed: 6,
        hidden: 9,
        head,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let net = Net::init(shape, 1e-5, &mut rng).unwrap();
    (inputs, seq.frames(), net)
}

/// With `expected_pose` a classification network returns every frame's softmax, and the
/// clusters it feeds back are those of argmax decoding: each frame's most likely cluster is
/// the cluster argmax decoding chose.
#[test]
fn expected_pose_decoding_returns_the_softmax_of_the_argmax_path() {
    let k = 6;
    let (inputs, n, net) = tiny_decoder("expected", Head::Classify { k }, 9);
    let argmax = InferNet::new(&net).unwrap();
    let soft = InferNet::new(&net).unwrap().with_expected_pose(true);
    let pre = argmax.precompute(&inputs).unwrap();
    let (Decoded::Clusters(ids), _) = argmax.decode(&pre, n, &Init::Cluster(2), None) else {
        panic!("argmax decoding returns clusters");
    };
    let (Decoded::Probabilities(p), _) = soft.decode(&pre, n, &Init::Cluster(2), None) else {
        panic!("expected-pose decoding returns probabilities");
    };
    assert_eq!(p.len(), n * k);
    let mut changes = 0;
    for (t, row) in p.chunks(k).enumerate() {
        let sum: f32 = row.iter().sum();
        assert!((sum - 1.0).abs() < 1e-5, "frame {t}: {sum}");
        let best = (0..k).fold(0, |b, i| if row[i] > row[b] { i } else { b });
        assert_eq!(best, ids[t] as usize, "frame {t}");
        assert!(
            row[best] < 1.0,
            "a softmax of finite logits is never one-hot"
        );
        changes += usize::from(t > 0 && ids[t] != ids[t - 1]);
    }
    assert!(
        changes > 0,
        "the argmax never changed, so the feedback path is untested"
    );
}

/// Without pose feedback the previous-pose input stays the initial one at every frame: free
/// decoding equals decoding forced with the initial cluster (coordinates) throughout, and
/// differs from decoding with feedback.
#[test]
fn without_pose_feedback_the_previous_pose_input_stays_constant() {
    for head in [Head::Classify { k: 6 }, Head::Regress { dim: 75 }] {
        let (inputs, n, net) = tiny_decoder("nofeedback", head, 8);
        let with = InferNet::new(&net).unwrap();
        let without = InferNet::new(&net).unwrap().with_pose_feedback(false);
        let pre = with.precompute(&inputs).unwrap();
        let (init, constant) = match head {
            Head::Classify { .. } => (Init::Cluster(3), Decoded::Clusters(vec![3; n])),
            Head::Regress { dim } => (
                Init::Coords(vec![0.25; dim]),
                Decoded::Coords(vec![0.25; n * dim]),
            ),
        };
        let (free, _) = without.decode(&pre, n, &init, None);
        let (forced, _) = with.decode(&pre, n, &init, Some(&constant));
        assert_eq!(free, forced, "{head:?}");
        let (fed_back, _) = with.decode(&pre, n, &init, None);
        assert_ne!(
            free, fed_back,
            "{head:?}: feeding back changed nothing, the test cannot tell"
        );
    }
}

/// Not a check: prints where a small-preset training step spends its time
/// (`cargo test --release -p you2me-model step_profile -- --ignored --nocapture`).
#[test]
#[ignore]
fn step_profile() {
    use std::time::Instant;
    let seq = sequence(&SynthOptions::new("prof", 600, 3));
    let spec = spec_for(&seq, 64);
    let rows = openpose_rows(&seq).unwrap();
    let inputs = assemble(&spec, &seq, Some(&rows)).unwrap();
    let shape = NetShape {
        static_dim: spec.static_dim(),
        scene_dim: 64,
        embed: 32,
        hidden: 64,
        head: Head::Classify { k: 64 },
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let net = Net::init(shape, 1e-5, &mut rng).unwrap();
    let (t, b) = (64usize, 8usize);
    let dev = Device::Cpu;
    let n = t * b;
    let mk = || Batch {
        t,
        b,
        stat: std::sync::Arc::new(inputs.stat[..n * inputs.static_dim].to_vec()),
        scene: Some(Tensor::from_slice(&inputs.scene[..n * 64], (n, 64), &dev).unwrap()),
        prev: Tensor::from_vec((0..n as u32).map(|i| i % 64).collect::<Vec<_>>(), n, &dev).unwrap(),
        target: Targets::Clusters((0..n as u32).map(|i| (i * 7) % 64).collect()),
        mask: vec![1.0; n],
        count: n as f64,
    };
    let (mut tf, mut tl, mut tb) = (0.0, 0.0, 0.0);
    let reps = 50;
    for _ in 0..reps {
        let batch = mk();
        let s = Instant::now();
        let (h, _) = net.hidden(&batch, true).unwrap();
        tf += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let loss = net.loss(&h, batch).unwrap();
        let _ = loss.to_scalar::<f32>().unwrap();
        tl += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let _g = loss.backward().unwrap();
        tb += s.elapsed().as_secs_f64();
    }
    let ms = |x: f64| x / reps as f64 * 1e3;
    eprintln!(
        "per step: hidden {:.2} ms, loss {:.2} ms, backward {:.2} ms",
        ms(tf),
        ms(tl),
        ms(tb)
    );
}

fn cpu_seconds() -> f64 {
    // utime + stime of this process, in clock ticks (100 Hz on Linux)
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

/// Not a check: the paper-size decoding loop alone
/// (`cargo test --release -p you2me-model decode_profile -- --ignored --nocapture`).
#[test]
#[ignore]
fn decode_profile() {
    use std::time::Instant;
    let shape = NetShape {
        static_dim: 185,
        scene_dim: 64,
        embed: 256,
        hidden: 512,
        head: Head::Classify { k: 700 },
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let net = Net::init(shape, 1e-5, &mut rng).unwrap();
    let n = 1000;
    let pre: Vec<f32> = (0..n * 2048)
        .map(|i| ((i % 97) as f32 - 48.0) / 100.0)
        .collect();
    for (half, parallel) in [(false, false), (false, true), (true, false), (true, true)] {
        let inf = InferNet::with_precision(&net, half).unwrap();
        let (c0, w0) = (cpu_seconds(), Instant::now());
        if parallel {
            rayon::join(
                || inf.decode(&pre, n, &Init::Cluster(0), None),
                || inf.decode(&pre, n, &Init::Cluster(0), None),
            );
        } else {
            inf.decode(&pre, n, &Init::Cluster(0), None);
        }
        let (c, w) = (cpu_seconds() - c0, w0.elapsed().as_secs_f64());
        eprintln!("half={half} parallel={parallel}: {n} frames in {w:.3}s wall, {c:.2}s cpu -> {:.0} frames/s per network wall", n as f64 / w);
    }
}

/// Two wearers who differ only in torso yaw but share a camera path (the same frames,
/// homographies, keypoints and interactee) get identical o_t of every kind: nothing of the
/// wearer's ground truth reaches the input.
#[test]
fn ot_does_not_depend_on_the_wearers_torso_yaw() {
    use you2me_core::frame::to_person_centric;
    use you2me_core::Capture;
    for capture in [Capture::Kinect, Capture::Panoptic] {
        let mut o = SynthOptions::new("5-convo2", 60, 11);
        o.capture = capture;
        let seq = sequence(&o);
        let mut turned = seq.clone();
        for (t, pose) in turned.wearer_released.iter_mut().enumerate() {
            // a yaw about the capture's vertical through the chest, different every frame
            let a = 0.7 + 0.05 * t as f64;
            let (s, c) = a.sin_cos();
            let o = you2me_core::frame::chest_origin(capture, pose);
            for p in pose.iter_mut() {
                let (x, z) = (p[0] - o[0], p[2] - o[2]);
                p[0] = o[0] + c * x + s * z;
                p[2] = o[2] - s * x + c * z;
            }
        }
        let mut changed = 0;
        for (t, pose) in turned.wearer_released.iter().enumerate() {
            let (pc, bf) = to_person_centric(capture, pose).unwrap();
            changed += usize::from(
                seq.body_frames[t].is_some_and(|b| (b.axes[0][0] - bf.axes[0][0]).abs() > 1e-3),
            );
            turned.wearer_pc[t] = pc;
            turned.body_frames[t] = Some(bf);
        }
        assert!(
            changed > 50,
            "{capture}: the wearers' frames must differ for the test to mean anything"
        );
        let bits = |rows: Vec<Vec<f64>>| -> Vec<Vec<u64>> {
            rows.iter()
                .map(|r| r.iter().map(|v| v.to_bits()).collect())
                .collect()
        };
        for input in [
            OtInput::Gt3d,
            OtInput::Openpose,
            OtInput::OpenposeCentred,
            OtInput::OpenposeArticulation,
        ] {
            let a = crate::features::native_rows(input, None, &seq).unwrap();
            let b = crate::features::native_rows(input, None, &turned).unwrap();
            assert_eq!(
                bits(a),
                bits(b),
                "{capture} {input:?}: o_t depends on the wearer's yaw"
            );
        }
    }
}
