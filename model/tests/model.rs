//! Behaviour of the You2Me model on synthetic data with a known link between the two people
//! (`you2me_model::synthetic`): the wearer's arms answer the interactee's, or (independent
//! data) move on their own.
//!
//! Trainings are shared between tests and serialised by one lock, so the two cores go to the
//! two networks of one model rather than to competing tests.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use you2me_baselines::Method;
use you2me_core::format::SequenceData;
use you2me_core::{Capture, PersonCentricPose};
use you2me_model::synthetic::{sequence, sequences, SynthOptions};
use you2me_model::{load, train, train_model, ModelError, OtInput, OtSource, You2MeModel, METHODS};

/// Epochs of the behavioural trainings (small preset otherwise).
const EPOCHS: usize = 16;

fn small(epochs: usize) -> serde_json::Value {
    serde_json::json!({"preset": "small", "epochs": epochs})
}

fn quiet(_: usize, _: usize, _: f64) {}

/// Held by every test while it trains.
fn training() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

struct Data {
    train: Vec<SequenceData>,
    test: Vec<SequenceData>,
}

fn data(coupled: bool) -> &'static Data {
    static COUPLED: OnceLock<Data> = OnceLock::new();
    static INDEPENDENT: OnceLock<Data> = OnceLock::new();
    let cell = if coupled { &COUPLED } else { &INDEPENDENT };
    cell.get_or_init(|| Data {
        train: sequences("train", 6, 500, 1, coupled),
        test: sequences("test", 2, 500, 1001, coupled),
    })
}

fn scratch() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().unwrap()).path()
}

type Trained = Arc<(You2MeModel, PathBuf)>;

/// One trained model per (method, coupled, config), trained once.
fn trained(method: &str, coupled: bool, config: serde_json::Value) -> Trained {
    static CACHE: OnceLock<Mutex<HashMap<String, Trained>>> = OnceLock::new();
    let key = format!("{method}-{coupled}-{config}");
    let mut cache = CACHE
        .get_or_init(|| Mutex::new(HashMap::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(m) = cache.get(&key) {
        return m.clone();
    }
    let dir = scratch().join(format!("m{}", cache.len()));
    let _guard = training();
    let t0 = std::time::Instant::now();
    let (model, _) =
        train_model(method, &data(coupled).train, Some(&config), 1, &dir, &quiet).unwrap();
    eprintln!("trained {key} in {:.1}s", t0.elapsed().as_secs_f64());
    let m = Arc::new((model, dir));
    cache.insert(key, m.clone());
    m
}

/// Mean per-joint error in cm (1 shoulder width = 30 cm) over the upper joints, the lower
/// joints and all joints.
fn errors(seqs: &[SequenceData], preds: &[Vec<PersonCentricPose>]) -> (f64, f64, f64) {
    let set = seqs[0].joint_set();
    let (mut u, mut l, mut a, mut n) = (0.0, 0.0, 0.0, 0.0);
    for (s, p) in seqs.iter().zip(preds) {
        assert_eq!(p.len(), s.frames());
        for (g, q) in s.wearer_pc.iter().zip(p) {
            assert_eq!(q.len(), set.len());
            let d = |j: usize| you2me_core::skeleton::dist(g[j], q[j]);
            u += set.upper().iter().map(|&j| d(j)).sum::<f64>() / set.upper().len() as f64;
            l += set.lower().iter().map(|&j| d(j)).sum::<f64>() / set.lower().len() as f64;
            a += (0..set.len()).map(d).sum::<f64>() / set.len() as f64;
            n += 1.0;
        }
    }
    (u / n * 30.0, l / n * 30.0, a / n * 30.0)
}

fn score(model: &You2MeModel, seqs: &[SequenceData], ot: &OtSource) -> (f64, f64, f64) {
    let preds: Vec<Vec<PersonCentricPose>> = seqs
        .iter()
        .map(|s| model.predict_with(s, ot).unwrap())
        .collect();
    errors(seqs, &preds)
}

#[test]
fn second_person_pose_helps_only_when_it_carries_information() {
    let coupled = data(true);
    let ours = trained("ours", true, small(EPOCHS));
    let no_ot = trained("ours-no-ot", true, small(EPOCHS));
    let (o, n) = (
        score(&ours.0, &coupled.test, &OtSource::OpenPose),
        score(&no_ot.0, &coupled.test, &OtSource::OpenPose),
    );
    eprintln!("coupled: ours {o:.2?} ours-no-ot {n:.2?} (upper, lower, all cm)");
    assert!(
        o.0 < 0.8 * n.0,
        "o_t should cut the upper-body error by at least 20%: ours {:.2} vs ours-no-ot {:.2}",
        o.0,
        n.0
    );

    let indep = data(false);
    let ours_i = trained("ours", false, small(EPOCHS));
    let no_ot_i = trained("ours-no-ot", false, small(EPOCHS));
    let (oi, ni) = (
        score(&ours_i.0, &indep.test, &OtSource::OpenPose),
        score(&no_ot_i.0, &indep.test, &OtSource::OpenPose),
    );
    eprintln!("independent: ours {oi:.2?} ours-no-ot {ni:.2?}");
    let rel = (oi.0 - ni.0).abs() / ni.0;
    assert!(
        rel < 0.12,
        "with o_t independent of the wearer the gap should vanish: {:.2} vs {:.2} ({:.0}%)",
        oi.0,
        ni.0,
        rel * 100.0
    );
}

#[test]
fn wrong_second_person_inputs_score_worse() {
    let d = data(true);
    let ours = trained("ours", true, small(EPOCHS));
    let right = score(&ours.0, &d.test, &OtSource::OpenPose);
    let zero = score(&ours.0, &d.test, &OtSource::Zero);
    let still = score(&ours.0, &d.test, &OtSource::Still);
    // o_t of another sequence (the independent data's, another activity's stand-in)
    let other = ours
        .0
        .random_ot_rows(Capture::Kinect, &data(false).test[0])
        .unwrap();
    let random = score(&ours.0, &d.test, &OtSource::Random { rows: other });
    eprintln!("openpose {right:.2?} zero {zero:.2?} still {still:.2?} random {random:.2?}");
    assert!(
        zero.0 > 1.3 * right.0,
        "Zero o_t should be clearly worse: {:.2} vs {:.2}",
        zero.0,
        right.0
    );
    assert!(
        still.0 > 1.1 * right.0,
        "Still o_t should be worse: {:.2} vs {:.2}",
        still.0,
        right.0
    );
    assert!(
        random.0 > 1.1 * right.0,
        "Random o_t should be worse: {:.2} vs {:.2}",
        random.0,
        right.0
    );
}

#[test]
fn classification_beats_regression() {
    let d = data(true);
    let ours = trained("ours", true, small(EPOCHS));
    let reg = trained("ours-regression", true, small(EPOCHS));
    let (c, r) = (
        score(&ours.0, &d.test, &OtSource::OpenPose),
        score(&reg.0, &d.test, &OtSource::OpenPose),
    );
    eprintln!("classification {c:.2?} regression {r:.2?}");
    assert!(
        c.2 < 0.95 * r.2,
        "classification should beat regression overall: {:.2} vs {:.2}",
        c.2,
        r.2
    );
    assert_eq!(
        reg.0.vocabulary(Capture::Kinect),
        None,
        "regression has no vocabulary"
    );
}

#[test]
fn reloaded_model_predicts_identically_and_the_card_is_complete() {
    let d = data(true);
    let ours = trained("ours", true, small(EPOCHS));
    let loaded = load(&ours.1).unwrap();
    for s in &d.test {
        for ot in [OtSource::OpenPose, OtSource::Zero, OtSource::Still] {
            let a = ours.0.predict_with(s, &ot).unwrap();
            let b = loaded.predict_with(s, &ot).unwrap();
            assert!(
                a == b,
                "{}: reloaded predictions differ ({})",
                s.meta.sequence,
                ot.name()
            );
        }
        assert!(
            loaded.predict(s).unwrap() == ours.0.predict_with(s, &OtSource::OpenPose).unwrap(),
            "Method::predict = OpenPose"
        );
    }
    assert_eq!(loaded.name(), "ours");
    let card = loaded.card();
    assert_eq!(card.method, "ours");
    assert_eq!(card.train_sequences.len(), 6);
    assert_eq!(card.config["hidden"], 64);
    // wall-clock time is measured but not written (byte-identical model folders)
    assert_eq!(card.training_seconds, 0.0);
    let q = &card.parameters["captures"]["kinect"]["quantisation"];
    let upper = q["mean_distance_to_nearest_cluster_cm"]["upper"]
        .as_f64()
        .unwrap();
    let joined = q["joined_quantised_to_continuous_cm"].as_f64().unwrap();
    assert!(
        upper > 0.0 && upper < 10.0 && joined > 0.0 && joined < 10.0,
        "quantisation errors: {q}"
    );
    let v = loaded.vocabulary(Capture::Kinect).unwrap();
    assert_eq!(
        v.codebooks
            .iter()
            .map(|c| c.centroids.len())
            .collect::<Vec<_>>(),
        vec![64, 16]
    );
    assert_eq!(v.codebooks[0].joints, Capture::Kinect.joint_set().upper());
    for f in [
        "model.json",
        "kinect/part.json",
        "kinect/vocab.json",
        "kinect/upper.safetensors",
        "kinect/lower.safetensors",
        "kinect/upper.ckpt.safetensors",
    ] {
        assert!(ours.1.join(f).exists(), "{f} missing");
    }
    let leftovers: Vec<_> = std::fs::read_dir(ours.1.join("kinect"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// Decoding block by block (the streaming evaluation) carries the LSTM state and the fed-back
/// output across blocks: any block size gives the whole sequence's poses, bit for bit, for
/// cluster and coordinate heads, and for random o_t, which is cycled over the whole sequence.
#[test]
fn block_by_block_prediction_is_the_whole_sequence_prediction() {
    let d = data(true);
    let s = &d.test[0];
    let n = s.frames();
    let rows: Vec<Vec<f64>> = d.test[1]
        .keypoints
        .iter()
        .take(77)
        .map(|k| k.normalised())
        .collect();
    for method in ["ours", "ours-regression"] {
        let m = trained(method, true, small(EPOCHS));
        for ot in [OtSource::OpenPose, OtSource::Random { rows: rows.clone() }] {
            let whole = m.0.predict_with(s, &ot).unwrap();
            for block in [1usize, 37, n - 1, n + 5] {
                let mut stepper = m.0.stepper_with(s.meta.capture, ot.clone()).unwrap();
                let mut got = Vec::new();
                for start in (0..n).step_by(block) {
                    got.extend(stepper.step(&s.frames_range(start, start + block)).unwrap());
                }
                assert!(
                    got == whole,
                    "{method}, {}, blocks of {block}: differs from the whole-sequence prediction",
                    ot.name()
                );
            }
        }
        // the Method interface hands out the same stepper (default o_t source)
        let mut st =
            m.0.stepper(s.meta.capture)
                .unwrap()
                .expect("the You2Me model streams");
        let mut got = st.step(&s.frames_range(0, 100)).unwrap();
        got.extend(st.step(&s.frames_range(100, n)).unwrap());
        assert!(got == m.0.predict(s).unwrap(), "{method}: Method::stepper");
    }
}

#[test]
fn training_resumes_from_the_last_checkpoint() {
    let _guard = training();
    let train_seqs = sequences("resume", 2, 200, 7, true);
    let test = sequence(&SynthOptions::new("resume-test", 150, 8));
    let dir = tempfile::tempdir().unwrap();
    let (fresh, resumed) = (dir.path().join("fresh"), dir.path().join("resumed"));
    let calls = Mutex::new(Vec::new());
    let record = |e: usize, t: usize, l: f64| calls.lock().unwrap().push((e, t, l));
    let card2 = train("ours", &train_seqs, Some(&small(2)), 3, &fresh, &quiet).unwrap();
    // "killed" after epoch 1: a run that stops there, then a run asking for 2 epochs
    train("ours", &train_seqs, Some(&small(1)), 3, &resumed, &record).unwrap();
    assert_eq!(
        calls.lock().unwrap().iter().map(|c| (c.0, c.1)).max(),
        Some((2, 2))
    );
    calls.lock().unwrap().clear();
    let card = train("ours", &train_seqs, Some(&small(2)), 3, &resumed, &record).unwrap();
    let mut seen: Vec<(usize, usize)> = calls.lock().unwrap().iter().map(|c| (c.0, c.1)).collect();
    seen.sort();
    assert_eq!(
        seen,
        vec![(3, 4), (4, 4)],
        "only the second epoch of each network runs; epochs count globally"
    );
    for net in ["upper", "lower"] {
        let r = &card.parameters["captures"]["kinect"]["networks"][net];
        assert_eq!(r["epochs_resumed"], 1, "{net}: {r}");
        assert_eq!(r["epochs_trained"], 1);
        let f = &card2.parameters["captures"]["kinect"]["networks"][net];
        assert_eq!(
            r["loss_per_epoch"], f["loss_per_epoch"],
            "{net}: the resumed run retraces the uninterrupted one"
        );
    }
    let a = load(&fresh)
        .unwrap()
        .predict_with(&test, &OtSource::OpenPose)
        .unwrap();
    let b = load(&resumed)
        .unwrap()
        .predict_with(&test, &OtSource::OpenPose)
        .unwrap();
    assert!(
        a == b,
        "resumed training must end exactly where uninterrupted training ends"
    );

    // A different setting does not resume: it starts over and says why.
    let other = serde_json::json!({"preset": "small", "epochs": 2, "hidden": 32});
    let card3 = train("ours", &train_seqs, Some(&other), 3, &resumed, &quiet).unwrap();
    let r = &card3.parameters["captures"]["kinect"]["networks"]["upper"];
    assert_eq!(r["epochs_resumed"], 0);
    assert!(
        r["checkpoint_discarded"]
            .as_str()
            .unwrap()
            .contains("not resumed"),
        "{r}"
    );
}

#[test]
fn ground_truth_3d_needs_a_model_trained_with_it() {
    let d = data(true);
    let ours = trained("ours", true, small(EPOCHS));
    let err = ours
        .0
        .predict_with(&d.test[0], &OtSource::GroundTruth3d)
        .unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ModelError::OtSource { .. }), "{msg}");
    assert!(
        msg.contains("ot_input") && msg.contains("you2me-bench train --method ours"),
        "{msg}"
    );

    let gt = trained(
        "ours",
        true,
        serde_json::json!({"preset": "small", "epochs": EPOCHS, "ot_input": "gt3d"}),
    );
    assert_eq!(gt.0.ot_input(Capture::Kinect), Some(OtInput::Gt3d));
    let g = score(&gt.0, &d.test, &OtSource::GroundTruth3d);
    let no_ot = trained("ours-no-ot", true, small(EPOCHS));
    let n = score(&no_ot.0, &d.test, &OtSource::OpenPose);
    eprintln!("gt3d {g:.2?} ours-no-ot {n:.2?}");
    assert!(
        g.0 < 0.8 * n.0,
        "the interactee's 3D pose should help as much: {:.2} vs {:.2}",
        g.0,
        n.0
    );
    // Method::predict uses the model's own input; OpenPose keypoints do not fit it
    assert!(
        gt.0.predict(&d.test[0]).unwrap()
            == gt
                .0
                .predict_with(&d.test[0], &OtSource::GroundTruth3d)
                .unwrap()
    );
    assert!(gt
        .0
        .predict_with(&d.test[0], &OtSource::OpenPose)
        .unwrap_err()
        .to_string()
        .contains("gt3d"));
    // Random rows must have the model's o_t size
    let bad =
        gt.0.predict_with(
            &d.test[0],
            &OtSource::Random {
                rows: vec![vec![0.0; 50]],
            },
        )
        .unwrap_err();
    assert!(bad.to_string().contains("75"), "{bad}");
}

#[test]
fn every_variant_trains_and_captures_get_their_own_part() {
    let _guard = training();
    let mut seqs = sequences("k", 2, 160, 11, true);
    for i in 0..2 {
        let mut o = SynthOptions::new(&format!("p{i}"), 160, 21 + i);
        o.capture = Capture::Panoptic;
        seqs.push(sequence(&o));
    }
    let dir = tempfile::tempdir().unwrap();
    let cfg = serde_json::json!({"preset": "small", "epochs": 1, "k_single": 32});
    for &m in METHODS {
        let out = dir.path().join(m);
        let card = train(m, &seqs, Some(&cfg), 1, &out, &quiet).unwrap();
        assert_eq!(card.method, m);
        let model = load(&out).unwrap();
        for s in [&seqs[0], &seqs[2]] {
            let p = model.predict(s).unwrap();
            assert_eq!(p.len(), s.frames(), "{m}");
            assert!(
                p.iter().all(|q| q.len() == s.joint_set().len()
                    && q.iter().all(|v| v.iter().all(|x| x.is_finite()))),
                "{m}"
            );
        }
        let (ot, xt) = (
            card.parameters["captures"]["panoptic"]["inputs"]["o_t"]
                .as_u64()
                .unwrap(),
            card.parameters["captures"]["panoptic"]["inputs"]["s_t"]
                .as_u64()
                .unwrap(),
        );
        assert_eq!(
            ot > 0,
            !m.contains("no-ot") && !m.contains("no-both"),
            "{m}: o_t {ot}"
        );
        assert_eq!(
            xt > 0,
            !m.contains("no-xt") && !m.contains("no-both"),
            "{m}: s_t {xt}"
        );
        if m == "ours-single" {
            assert_eq!(
                model.vocabulary(Capture::Panoptic).unwrap().codebooks.len(),
                1
            );
            assert_eq!(
                model.vocabulary(Capture::Panoptic).unwrap().codebooks[0]
                    .centroids
                    .len(),
                32
            );
        }
    }
    // Panoptic GT 3D lives in the interactee's own frame: 19 joints x 3
    let gt = dir.path().join("gt3d-panoptic");
    train(
        "ours",
        &seqs[2..],
        Some(&serde_json::json!({"preset": "small", "epochs": 1, "ot_input": "gt3d"})),
        1,
        &gt,
        &quiet,
    )
    .unwrap();
    let card = load(&gt).unwrap();
    assert_eq!(
        card.card().parameters["captures"]["panoptic"]["inputs"]["o_t"],
        57
    );
    assert_eq!(card.predict(&seqs[2]).unwrap().len(), 160);
    // a part saved without the o_t frame (an older version's, in the wearer's frame) is refused
    let part = gt.join("panoptic/part.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&part).unwrap()).unwrap();
    assert_eq!(v["inputs"]["ot_frame"], "interactee");
    v["inputs"].as_object_mut().unwrap().remove("ot_frame");
    std::fs::write(&part, serde_json::to_string(&v).unwrap()).unwrap();
    let err = load(&gt)
        .err()
        .expect("a part without its o_t frame is refused")
        .to_string();
    assert!(
        err.contains("retrain") && err.contains("part.json"),
        "{err}"
    );
    // a model without a Kinect part says so
    let err = card
        .predict_with(&seqs[0], &OtSource::GroundTruth3d)
        .unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::MissingCapture {
                capture: Capture::Kinect,
                ..
            }
        ),
        "{err}"
    );
}

/// Training on the network's own previous outputs is reproducible and trains other networks
/// than teacher forcing; regression takes it too.
#[test]
fn own_feedback_trains_reproducibly_and_unlike_teacher_forcing() {
    let d = data(true);
    let _guard = training();
    let dir = tempfile::tempdir().unwrap();
    let weights = |name: &str, method: &str, cfg: serde_json::Value, net: &str| {
        let out = dir.path().join(name);
        train(method, &d.train, Some(&cfg), 3, &out, &quiet).unwrap();
        let model = load(&out).unwrap();
        assert!(model
            .predict(&d.test[0])
            .unwrap()
            .iter()
            .all(|q| q.iter().all(|v| v.iter().all(|x| x.is_finite()))));
        std::fs::read(out.join(format!("kinect/{net}.safetensors"))).unwrap()
    };
    let own = serde_json::json!({"preset": "small", "epochs": 2, "own_feedback": true});
    let a = weights("a", "ours", own.clone(), "upper");
    assert!(
        a == weights("b", "ours", own.clone(), "upper"),
        "one seed, one network"
    );
    assert!(
        a != weights("forced", "ours", small(2), "upper"),
        "teacher forcing trains the same"
    );
    weights("regression", "ours-regression", own, "full");
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let _guard = training();
    let seqs = sequences("e", 1, 80, 5, true);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    assert!(matches!(
        train("theirs", &seqs, None, 1, &out, &quiet),
        Err(ModelError::UnknownMethod(_))
    ));
    assert!(matches!(
        train("ours", &[], None, 1, &out, &quiet),
        Err(ModelError::NoTrainingData { .. })
    ));
    let e = train(
        "ours",
        &seqs,
        Some(&serde_json::json!({"hiden": 3})),
        1,
        &out,
        &quiet,
    )
    .unwrap_err();
    assert!(e.to_string().contains("hiden"), "{e}");
    // a training sequence without the interactee's 3D pose cannot train a gt3d model
    let mut no3d = seqs.clone();
    no3d[0].interactee_released = None;
    let e = train(
        "ours",
        &no3d,
        Some(&serde_json::json!({"preset": "small", "epochs": 1, "ot_input": "gt3d"})),
        1,
        &out,
        &quiet,
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("e0") && e.to_string().contains("3D"),
        "{e}"
    );
    // x_t needs scene features at test time if trained with them
    train("ours", &seqs, Some(&small(1)), 1, &out, &quiet).unwrap();
    let model = load(&out).unwrap();
    let mut s = seqs[0].clone();
    s.scene = None;
    let e = model.predict(&s).unwrap_err().to_string();
    assert!(e.contains("e0") && e.contains("scene"), "{e}");
    let mut s = seqs[0].clone();
    s.homography[3].pop();
    let e = model.predict(&s).unwrap_err().to_string();
    assert!(e.contains("frame 4") && e.contains("homography"), "{e}");
    assert!(matches!(
        model.predict_with(&seqs[0], &OtSource::Random { rows: vec![] }),
        Err(ModelError::OtSource { .. })
    ));
    // damaged files
    std::fs::write(out.join("kinect/upper.safetensors"), b"not tensors").unwrap();
    let e = load(&out).err().unwrap().to_string();
    assert!(e.contains("upper.safetensors"), "{e}");
    assert!(load(&dir.path().join("nothing")).is_err());
}

#[test]
fn lifted_keypoints_take_every_source_and_need_the_interactee_3d_to_train() {
    let d = data(true);
    let cfg = serde_json::json!({"preset": "small", "epochs": 2, "ot_input": "openpose_lifted"});
    let lifted = trained("ours", true, cfg.clone());
    assert_eq!(
        lifted.0.ot_input(Capture::Kinect),
        Some(OtInput::OpenposeLifted)
    );
    let test = &d.test[0];
    // the default source is the keypoints, lifted by the model's own lifter
    assert!(
        lifted.0.predict(test).unwrap()
            == lifted.0.predict_with(test, &OtSource::OpenPose).unwrap()
    );
    for source in [OtSource::Still, OtSource::Zero] {
        let p = lifted.0.predict_with(test, &source).unwrap();
        assert!(
            p.len() == test.frames()
                && p.iter()
                    .all(|q| q.iter().all(|v| v.iter().all(|x| x.is_finite()))),
            "{}",
            source.name()
        );
    }
    let rows = lifted
        .0
        .random_ot_rows(Capture::Kinect, &d.test[1])
        .unwrap();
    assert_eq!(
        rows[0].len(),
        75,
        "the lifted o_t is the 3J numbers of gt3d"
    );
    lifted
        .0
        .predict_with(test, &OtSource::Random { rows })
        .unwrap();
    // the lifter is saved with the model: the folder predicts what the trained model does
    assert!(load(&lifted.1).unwrap().predict(test).unwrap() == lifted.0.predict(test).unwrap());
    let spec = std::fs::read_to_string(lifted.1.join("kinect").join("part.json")).unwrap();
    assert!(spec.contains("\"lifter\""), "part.json holds the lifter");
    // without the interactee's ground truth there is nothing to fit the lifter on
    let mut bare = d.train.clone();
    bare[0].interactee_released = None;
    let _guard = training();
    let dir = tempfile::tempdir().unwrap();
    let err = train("ours", &bare, Some(&cfg), 1, dir.path(), &quiet)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("openpose_lifted") && err.contains("interactee 3D"),
        "{err}"
    );
}

#[test]
fn a_seed_gives_byte_identical_model_folders() {
    let d = data(true);
    let _guard = training();
    let dir = tempfile::tempdir().unwrap();
    let cfg = serde_json::json!({"preset": "small", "epochs": 2, "ot_input": "openpose_lifted"});
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    train("ours", &d.train, Some(&cfg), 7, &a, &quiet).unwrap();
    train("ours", &d.train, Some(&cfg), 7, &b, &quiet).unwrap();
    let mut files = Vec::new();
    let mut stack = vec![a.clone()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap() {
            let path = e.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                files.push(path.strip_prefix(&a).unwrap().to_path_buf());
            }
        }
    }
    files.sort();
    // the checkpoints (several metadata keys) and the vocabulary's quantisation error too
    assert!(
        files
            .iter()
            .any(|f| f.to_string_lossy().ends_with(".ckpt.safetensors")),
        "{files:?}"
    );
    for f in &files {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{} differs",
            f.display()
        );
    }
}
