//! Raw ingest on synthetic clips.

use super::*;

#[test]
fn stream_interpolates_and_refuses_gaps() {
    let s = Stream::new(
        vec![0.0, 1.0, 2.0, 10.0],
        vec![
            vec![0.0, 1.0],
            vec![2.0, 0.5],
            vec![4.0, 1.0],
            vec![0.0, 1.0],
        ],
    );
    assert_eq!(s.at(0.5, &[]), Some(vec![1.0, 0.75]));
    assert_eq!(s.at(0.5, &[1]), Some(vec![1.0, 0.5]));
    assert_eq!(s.at(2.0, &[]), Some(vec![4.0, 1.0]));
    assert_eq!(s.at(-0.1, &[]), None);
    assert_eq!(s.at(5.0, &[]), None, "8 s gap > 2.5 x the median interval");
    assert_eq!(s.at(10.1, &[]), None);
}

#[test]
fn a_csv_read_as_queried_answers_as_the_whole_stream() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("k.csv");
    let mut text = String::from("timestamp_s");
    for j in 0..25 {
        text.push_str(&format!(",joint{j}_x,joint{j}_y,joint{j}_z"));
    }
    text.push('\n');
    // 30 Hz with a 1 s dropout after sample 20
    let times: Vec<f64> = (0..60)
        .map(|i| i as f64 / 30.0 + if i > 20 { 1.0 } else { 0.0 })
        .collect();
    for (i, t) in times.iter().enumerate() {
        text.push_str(&format!("{t}"));
        for k in 0..75 {
            text.push_str(&format!(",{}", (i * 7 + k) as f64 * 0.01));
        }
        text.push_str("\r\n");
    }
    std::fs::write(&p, text).unwrap();
    let samples = you2me_features::read_kinect_csv(&p).unwrap();
    let held = Stream::new(times.clone(), samples.iter().map(kinect_row).collect());
    let csv = CsvStream::new(&p, &times);
    // forward, on samples, inside the gap, outside, then backwards (the file is reopened)
    let mut queries: Vec<f64> = (-3..120).map(|i| i as f64 / 45.0).collect();
    queries.extend([times[5], times[40], 0.1, 2.5, 0.0]);
    for q in queries {
        assert_eq!(csv.at(q).unwrap(), held.at(q, &[]), "query {q}");
    }
}

#[test]
fn video_discovery_wants_exactly_one() {
    let d = tempfile::tempdir().unwrap();
    assert!(find_video(d.path())
        .unwrap_err()
        .to_string()
        .contains("no video"));
    std::fs::write(d.path().join("GOPR0001.MP4"), b"x").unwrap();
    assert_eq!(find_video(d.path()).unwrap(), d.path().join("GOPR0001.MP4"));
    std::fs::write(d.path().join("b.mov"), b"x").unwrap();
    assert!(find_video(d.path())
        .unwrap_err()
        .to_string()
        .contains("2 video files"));
}
