use opencv::{core, imgcodecs, prelude::*, videoio};
fn main() {
    let fourcc = videoio::VideoWriter::fourcc('a', 'v', 'c', '1').unwrap();
    let mut w = videoio::VideoWriter::new_with_backend("/tmp/vg.mp4", videoio::CAP_FFMPEG, fourcc, 30.0, core::Size::new(228, 228), true).unwrap();
    for n in 1..=12 {
        let bytes = std::fs::read(format!("/tmp/u1/kinect/catch41/synchronized/frames/imxx{n}.jpg")).unwrap();
        let img = imgcodecs::imdecode(&core::Vector::<u8>::from_slice(&bytes), imgcodecs::IMREAD_COLOR).unwrap();
        let mut p = Mat::default();
        core::copy_make_border(&img, &mut p, 0, 1, 0, 1, core::BORDER_REPLICATE, core::Scalar::default()).unwrap();
        w.write(&p).unwrap();
    }
    w.release().unwrap();
}
