use std::time::Instant;
use you2me_model::*;
use you2me_core::format::SequenceData;
use you2me_core::Pose;

fn err(seqs: &[SequenceData], preds: &[Vec<Pose>]) -> (f64, f64, f64) {
    let set = seqs[0].joint_set();
    let (mut u, mut l, mut a, mut n) = (0.0, 0.0, 0.0, 0.0);
    for (s, p) in seqs.iter().zip(preds) {
        for (g, q) in s.wearer_pc.iter().zip(p) {
            let d = |j: usize| you2me_core::skeleton::dist(g[j], q[j]);
            u += set.upper().iter().map(|&j| d(j)).sum::<f64>() / set.upper().len() as f64;
            l += set.lower().iter().map(|&j| d(j)).sum::<f64>() / set.lower().len() as f64;
            a += (0..set.len()).map(d).sum::<f64>() / set.len() as f64;
            n += 1.0;
        }
    }
    (u / n * 30.0, l / n * 30.0, a / n * 30.0)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let coupled = args.get(1).map(|s| s != "indep").unwrap_or(true);
    let epochs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(8);
    let methods: Vec<String> = args.get(3).map(|s| s.split(',').map(String::from).collect()).unwrap_or(vec!["ours".into(), "ours-no-ot".into(), "ours-regression".into()]);
    let extra: serde_json::Value = args.get(4).map(|s| serde_json::from_str(s).unwrap()).unwrap_or(serde_json::json!({}));
    let seed: u64 = std::env::var("SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(1);
    let train = synthetic::sequences("tr", 6, 500, seed, coupled);
    let test = synthetic::sequences("te", 2, 500, 1000 + seed, coupled);
    let mut cfg = serde_json::json!({"preset": "small", "epochs": epochs});
    for (k, v) in extra.as_object().unwrap() { cfg[k] = v.clone(); }
    for m in methods {
        let dir = std::env::temp_dir().join(format!("explore-{m}-{coupled}"));
        let _ = std::fs::remove_dir_all(&dir);
        let t0 = Instant::now();
        let card = you2me_model::train(&m, &train, Some(&cfg), seed, &dir, &|e, t, l| eprint!("\r{m} {e}/{t} loss {l:.4}   ")).unwrap();
        let secs = t0.elapsed().as_secs_f64();
        let model = load(&dir).unwrap();
        let preds: Vec<_> = test.iter().map(|s| model.predict_with(s, &OtSource::OpenPose).unwrap()).collect();
        let zero: Vec<_> = test.iter().map(|s| model.predict_with(s, &OtSource::Zero).unwrap()).collect();
        let trp: Vec<_> = train.iter().take(2).map(|s| model.predict_with(s, &OtSource::OpenPose).unwrap()).collect();
        let e = err(&test, &preds);
        let z = err(&test, &zero);
        let tr = err(&train[..2], &trp);
        eprintln!();
        println!("{m:16} {secs:5.1}s test upp {:.2} bot {:.2} all {:.2} | zero upp {:.2} all {:.2} | train upp {:.2} all {:.2}", e.0, e.1, e.2, z.0, z.2, tr.0, tr.2);
        if m == "ours" { println!("  quant {}", card.parameters["captures"]["kinect"]["quantisation"]); }
    }
}
