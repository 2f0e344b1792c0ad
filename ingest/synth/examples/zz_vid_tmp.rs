use opencv::{core, imgcodecs, prelude::*, videoio};
fn enc(path: &str, busy: bool) {
    let fourcc = videoio::VideoWriter::fourcc('a', 'v', 'c', '1').unwrap();
    let mut w = videoio::VideoWriter::new_with_backend(path, videoio::CAP_FFMPEG, fourcc, 30.0, core::Size::new(228, 228), true).unwrap();
    for n in 1..=90 {
        let bytes = std::fs::read(format!("/tmp/u1/kinect/catch41/synchronized/frames/imxx{n}.jpg")).unwrap();
        let img = imgcodecs::imdecode(&core::Vector::<u8>::from_slice(&bytes), imgcodecs::IMREAD_COLOR).unwrap();
        let mut p = Mat::default();
        core::copy_make_border(&img, &mut p, 0, 1, 0, 1, core::BORDER_REPLICATE, core::Scalar::default()).unwrap();
        if busy { let mut x = 0u64; for i in 0..3_000_000u64 { x = x.wrapping_mul(31).wrapping_add(i); } std::hint::black_box(x); }
        w.write(&p).unwrap();
    }
    w.release().unwrap();
}
fn main() {
    let mode = std::env::args().nth(1).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let busy: Vec<_> = (0..if mode == "load" {3} else {0}).map(|_| { let s = stop.clone(); std::thread::spawn(move || { let mut x = 0u64; while !s.load(std::sync::atomic::Ordering::Relaxed) { x = x.wrapping_add(1); } std::hint::black_box(x); }) }).collect();
    let hs: Vec<_> = (0..3).map(|i| { let m = mode.clone(); std::thread::spawn(move || enc(&format!("/tmp/vt_{m}{i}.mp4"), i == 1)) }).collect();
    for h in hs { h.join().unwrap(); }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for b in busy { b.join().unwrap(); }
}
