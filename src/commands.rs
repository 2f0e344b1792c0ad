//! synth, ingest, ingest-bag and inspect: flags parsed into library options, the library
//! called, where the output went printed.

use crate::cli::*;
use anyhow::{anyhow, Context};
use std::path::Path;

use crate::failure::{CmdResult, Failure};

use you2me_runner::progress::progress_bar;

pub fn parse_captures(s: &str) -> Result<Vec<you2me_core::Capture>, Failure> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let c = you2me_core::Capture::parse(part).ok_or_else(|| {
            Failure::Usage(format!(
                "--captures: unknown capture {part:?} (kinect, panoptic)"
            ))
        })?;
        if !out.contains(&c) {
            out.push(c);
        }
    }
    if out.is_empty() {
        return Err(Failure::Usage(
            "--captures: name at least one of kinect, panoptic".into(),
        ));
    }
    Ok(out)
}

pub fn run_synth(
    out: &Path,
    cfg: &you2me_synth::SynthConfig,
) -> anyhow::Result<you2me_synth::SynthSummary> {
    run_synth_with_noise(out, cfg, &you2me_synth::DetectorNoise::default())
}

pub fn run_synth_with_noise(
    out: &Path,
    cfg: &you2me_synth::SynthConfig,
    noise: &you2me_synth::DetectorNoise,
) -> anyhow::Result<you2me_synth::SynthSummary> {
    let pb = progress_bar(0, "synth");
    let summary = you2me_synth::generate_with_noise(out, cfg, noise, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    });
    pb.finish_and_clear();
    Ok(summary?)
}

pub fn synth(a: SynthArgs) -> CmdResult {
    if !(0.0..=1.0).contains(&a.coupling) {
        return Err(Failure::Usage(format!(
            "--coupling {}: must be between 0 and 1",
            a.coupling
        )));
    }
    if !(0.0..=you2me_synth::KINECT_ROLL_MAX_DEG).contains(&a.kinect_roll) {
        return Err(Failure::Usage(format!(
            "--kinect-roll {}: must be between 0 and {} degrees",
            a.kinect_roll,
            you2me_synth::KINECT_ROLL_MAX_DEG
        )));
    }
    if a.sequences_per_session == 0 {
        return Err(Failure::Usage(
            "--sequences-per-session must be at least 1".into(),
        ));
    }
    if a.frames < 20 || a.sequences_per_activity == 0 {
        return Err(Failure::Usage(
            "--frames must be at least 20 and --sequences-per-activity at least 1".into(),
        ));
    }
    let cfg = you2me_synth::SynthConfig {
        seed: a.seed,
        captures: parse_captures(&a.captures)?,
        sequences_per_activity: a.sequences_per_activity,
        frames: a.frames,
        coupling: a.coupling,
        sitting: !a.no_sitting,
        kinect_roll_deg: a.kinect_roll,
        sequences_per_session: a.sequences_per_session,
        unprocessed: a.unprocessed,
        homography: you2me_synth::HomographySource::parse(&a.homography)
            .ok_or_else(|| Failure::Usage(format!("--homography {}", a.homography)))?,
        imaging: you2me_synth::Imaging {
            exposure_sd: a.exposure_sd,
            shutter: a.shutter,
        },
        kinect: you2me_synth::KinectNoise {
            jitter_m: a.kinect_jitter,
            outlier_rate: a.kinect_outlier_rate,
            inferred: !a.no_kinect_inferred,
            facing_away: !a.no_kinect_facing_away,
            ..Default::default()
        },
        ..Default::default()
    };
    let noise = you2me_synth::DetectorNoise {
        self_occlusion: !a.no_self_occlusion,
        swap_rate: a.swap_rate,
        pixel_sigma: a.keypoint_pixel_sigma,
        body_sigma: a.keypoint_body_sigma,
        ..Default::default()
    };
    let s = run_synth_with_noise(&a.out, &cfg, &noise)?;
    println!(
        "wrote {} sequence(s), {} frames -> {}",
        s.sequences.len(),
        s.frames_written,
        a.out.display()
    );
    Ok(())
}

fn parse_shard(s: &str) -> Result<(usize, usize), Failure> {
    let bad = || {
        Failure::Usage(format!(
            "--shard {s:?}: expected K/N with 1 <= K <= N, e.g. 2/4"
        ))
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || k == 0 || k > n {
        return Err(bad());
    }
    Ok((k - 1, n))
}

pub fn ingest_tree(
    root: &Path,
    out: &Path,
    opts: &you2me_ingest::IngestOptions,
) -> anyhow::Result<you2me_ingest::IngestReport> {
    let pb = progress_bar(0, "ingest");
    let report = you2me_ingest::ingest(root, out, opts, &|done, total, name| {
        pb.set_length(total);
        pb.set_position(done);
        pb.set_message(name.to_string());
    });
    pb.finish_and_clear();
    Ok(report?)
}

pub fn ingest(a: IngestArgs) -> CmdResult {
    let mut opts = you2me_ingest::IngestOptions {
        jobs: a.jobs,
        keep_going: a.keep_going,
        no_images: a.no_images,
        recompute_homography: a.recompute_homography,
        raw: a.raw,
        level_kinect: a.level_kinect,
        ..Default::default()
    };
    let spec = you2me_ingest::scene::SceneSpec::parse(&a.scene)
        .map_err(|e| Failure::Usage(e.to_string()))?;
    opts.scene = you2me_ingest::scene::Scene::load(&spec)?;
    for spec in &a.offset {
        if let Err(e) = opts.offsets.add(spec) {
            return Err(Failure::Usage(e.to_string()));
        }
    }
    if let Some(s) = &a.shard {
        opts.shard = Some(parse_shard(s)?);
    }
    if let Some(p) = &a.wearer_map {
        opts.wearer_map = you2me_ingest::read_wearer_map(p)?;
    }
    let report = match ingest_tree(&a.release_root, &a.out, &opts) {
        Ok(r) => r,
        Err(e) => {
            if let Some(you2me_ingest::IngestError::Usage(m)) =
                e.downcast_ref::<you2me_ingest::IngestError>()
            {
                return Err(Failure::Usage(m.clone()));
            }
            return Err(Failure::Run(e));
        }
    };
    let m = &report.manifest;
    println!(
        "ingested {} sequence(s), skipped {} unchanged, {} failed -> {}",
        report.ingested.len(),
        report.skipped.len(),
        m.failed.len(),
        a.out.join("manifest.json").display()
    );
    for f in &m.failed {
        // escaped: a rejected folder name may hold control characters
        eprintln!(
            "failed: {} ({}): {}",
            f.sequence.escape_debug(),
            f.capture,
            f.error.escape_debug()
        );
    }
    if !m.failed.is_empty() && a.keep_going {
        // keep-going finished the good ones; the run as a whole still failed
        return Err(Failure::Run(anyhow!(
            "{} sequence(s) failed; see manifest.json",
            m.failed.len()
        )));
    }
    Ok(())
}

pub fn ingest_bag(a: IngestBagArgs) -> CmdResult {
    use you2me_ingest::rosbag::{BagOptions, SkeletonFrame};
    let frame = match a.skeleton_frame.as_str() {
        "kinect" => SkeletonFrame::Kinect,
        "optical" => SkeletonFrame::Optical,
        other => {
            return Err(Failure::Usage(format!(
                "--skeleton-frame {other}: expected kinect or optical"
            )))
        }
    };
    let spec = you2me_ingest::scene::SceneSpec::parse(&a.scene)
        .map_err(|e| Failure::Usage(e.to_string()))?;
    let scene = you2me_ingest::scene::Scene::load(&spec)?;
    let opts = BagOptions {
        scene,
        sequence: a.sequence.clone(),
        video_topic: a.video_topic,
        skeleton_topic: a.skeleton_topic,
        interactee_topic: a.interactee_topic,
        wearer_ns: a.wearer_ns,
        interactee_ns: a.interactee_ns,
        frame,
        openpose: a.openpose,
        images: !a.no_images,
        level_kinect: a.level_kinect,
    };
    match you2me_ingest::rosbag::ingest_bag(&a.bag, &a.out, &opts) {
        Ok(e) => {
            println!(
                "ingested {} ({} frames) -> {}",
                e.sequence,
                e.frames,
                a.out.join(&e.file).display()
            );
            for w in &e.warnings {
                eprintln!("warning: {w}");
            }
            Ok(())
        }
        Err(you2me_ingest::IngestError::Usage(m)) => Err(Failure::Usage(m)),
        Err(e) => Err(Failure::Run(e.into())),
    }
}

pub fn inspect(a: InspectArgs) -> CmdResult {
    let info = you2me_core::format::inspect(&a.file)
        .with_context(|| format!("inspect {}", a.file.display()))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(());
    }
    let m = &info.meta;
    println!(
        "{}: {} ({}, {}), {} frames at {} fps, {}x{}",
        info.file,
        m.sequence,
        m.capture,
        m.activity,
        m.frames,
        m.fps,
        m.image_width,
        m.image_height
    );
    println!(
        "  {} bytes, {} messages in {} chunk(s) ({})",
        info.bytes,
        info.messages,
        info.chunks,
        info.compression.join(",")
    );
    if let Some(w) = &m.wearer {
        println!(
            "  wearer: body {} by {} (score {:?})",
            w.body_id, w.rule, w.score
        );
    }
    for c in &info.channels {
        println!(
            "  {:<32} {:<26} {:>7} msgs ({})",
            c.topic, c.schema, c.messages, c.message_encoding
        );
    }
    for w in &m.warnings {
        println!("  warning: {w}");
    }
    Ok(())
}
