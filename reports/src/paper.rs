//! The numbers the You2Me paper (CVPR 2020) reports, for the "paper (other data)" columns.
//!
//! They were measured on the authors' data, split and models, so they are a point of
//! reference, not an expected value: the report always prints them beside, never instead of,
//! this benchmark's numbers. Sources: main-paper Tables 1, 2 and 3, and the supplementary
//! quantisation, per-joint and per-activity tables (`reference/you2me-paper.tex`).

use you2me_core::MethodId;

/// Upper / lower ("Bot") / all error in cm of one capture.
pub type Triple = [f64; 3];

/// One row of a paper table: Kinect and Panoptic numbers and where they come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    pub kinect: Triple,
    pub panoptic: Triple,
    pub source: &'static str,
}

pub const TABLE1: &str = "Table 1";
pub const TABLE2: &str = "Table 2";
pub const TABLE3: &str = "Table 3";
pub const SUPP_QUANT: &str = "supp. quantisation table";

const fn row(kinect: Triple, panoptic: Triple, source: &'static str) -> PaperRow {
    PaperRow {
        kinect,
        panoptic,
        source,
    }
}

/// Table 1 and, for methods it lacks, the row the paper reports elsewhere (Table 2 for the
/// ablations, the supplementary quantisation table for `Single` and `MotionGraph2`).
pub fn summary_row(method: &str) -> Option<PaperRow> {
    Some(match MethodId::parse(method)? {
        MethodId::Ours => row([15.3, 12.9, 14.3], [6.5, 12.0, 8.6], TABLE1),
        MethodId::OursNoOt => row([19.4, 15.6, 18.0], [11.2, 15.4, 12.8], TABLE1),
        MethodId::MotionGraph => row([24.4, 15.7, 21.2], [11.9, 20.7, 15.2], TABLE1),
        MethodId::DeconvNet => row([26.0, 20.3, 23.3], [18.3, 21.2, 19.4], TABLE1),
        MethodId::Stand => row([27.8, 23.1, 25.4], [10.6, 18.5, 13.5], TABLE1),
        MethodId::Sit => row([21.8, 43.3, 28.5], [17.3, 28.9, 21.6], TABLE1),
        MethodId::OursRegression => row([22.9, 20.0, 20.9], [12.3, 16.8, 14.6], TABLE1),
        MethodId::OursNoXt => row([16.1, 13.8, 15.3], [7.0, 13.3, 9.4], TABLE2),
        MethodId::OursNoBoth => row([20.0, 16.9, 18.8], [10.2, 15.3, 12.1], TABLE2),
        MethodId::OursSingle => row([17.0, 14.9, 15.5], [10.2, 14.7, 11.9], SUPP_QUANT),
        MethodId::MotionGraph2 => row([27.4, 14.8, 22.9], [13.9, 22.0, 16.9], SUPP_QUANT),
        _ => return None,
    })
}

/// The methods of the ablation table (Table 2 plus the supplementary `Single`), in order.
pub const ABLATIONS: [&str; 5] = [
    MethodId::Ours.name(),
    MethodId::OursNoOt.name(),
    MethodId::OursNoXt.name(),
    MethodId::OursNoBoth.name(),
    MethodId::OursSingle.name(),
];

/// The o_t sources of Table 3, in the paper's order, as canonical keys.
pub const OT_SOURCES: [&str; 6] = ["openpose", "gt3d", "still", "zero", "random", "predicted3d"];

/// Canonical key of an o_t source name as a user may spell it (`gt-3d`, `GT3D`, `predicted`).
pub fn ot_source_key(source: &str) -> String {
    let s: String = source
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_lowercase();
    match s.as_str() {
        "gt" | "gt3d" | "groundtruth" | "groundtruth3d" => "gt3d".into(),
        "predicted" | "predicted3d" | "pred3d" => "predicted3d".into(),
        "openpose" | "ot" | "default" => "openpose".into(),
        _ => s,
    }
}

/// The paper's name of a Table 3 row.
pub fn ot_source_title(key: &str) -> Option<&'static str> {
    Some(match key {
        "openpose" => "OpenPose 2D (default o_t)",
        "gt3d" => "GT 3D",
        "still" => "Still",
        "zero" => "Zero",
        "random" => "Random",
        "predicted3d" => "Predicted 3D",
        _ => return None,
    })
}

/// Table 3 (always with the `ours` model), by canonical source key.
pub fn ot_source_row(key: &str) -> Option<PaperRow> {
    Some(match key {
        "openpose" => row([15.3, 12.9, 14.3], [6.5, 12.0, 8.6], TABLE3),
        "gt3d" => row([13.8, 12.3, 13.2], [6.0, 8.7, 6.9], TABLE3),
        "still" => row([20.5, 15.6, 18.7], [11.7, 16.0, 13.1], TABLE3),
        "zero" => row([21.0, 16.1, 19.1], [11.5, 16.8, 13.3], TABLE3),
        "random" => row([22.4, 16.6, 20.4], [11.8, 17.7, 14.3], TABLE3),
        "predicted3d" => row([19.3, 15.2, 17.8], [11.0, 16.8, 13.0], TABLE3),
        _ => return None,
    })
}

/// The joint groups of the supplementary per-joint table. Each group is the mean of the
/// named joints' errors. Panoptic `joints19` has neither hands nor feet, so the paper's
/// Panoptic "hands" and "feet" can only be the wrists and ankles; that is what is used.
pub struct JointGroup {
    pub name: &'static str,
    pub kinect: &'static [&'static str],
    pub panoptic: &'static [&'static str],
}

pub const JOINT_GROUPS: [JointGroup; 6] = [
    JointGroup {
        name: "shoulders",
        kinect: &["ShoulderLeft", "ShoulderRight"],
        panoptic: &["lShoulder", "rShoulder"],
    },
    JointGroup {
        name: "elbows",
        kinect: &["ElbowLeft", "ElbowRight"],
        panoptic: &["lElbow", "rElbow"],
    },
    JointGroup {
        name: "hands",
        kinect: &["HandLeft", "HandRight"],
        panoptic: &["lWrist", "rWrist"],
    },
    JointGroup {
        name: "hips",
        kinect: &["HipLeft", "HipRight"],
        panoptic: &["lHip", "rHip"],
    },
    JointGroup {
        name: "knees",
        kinect: &["KneeLeft", "KneeRight"],
        panoptic: &["lKnee", "rKnee"],
    },
    JointGroup {
        name: "feet",
        kinect: &["FootLeft", "FootRight"],
        panoptic: &["lAnkle", "rAnkle"],
    },
];

/// Supplementary per-joint table: (Kinect, Panoptic) per group of [`JOINT_GROUPS`].
pub fn joint_group_row(method: &str) -> Option<[(f64, f64); 6]> {
    Some(match MethodId::parse(method)? {
        MethodId::Ours => [
            (4.1, 3.0),
            (8.5, 6.6),
            (15.9, 9.0),
            (5.3, 5.6),
            (10.1, 9.3),
            (16.6, 15.2),
        ],
        MethodId::OursNoOt => [
            (4.6, 3.9),
            (13.6, 13.7),
            (28.1, 18.3),
            (7.5, 6.9),
            (13.5, 13.3),
            (20.7, 21.3),
        ],
        MethodId::MotionGraph => [
            (5.6, 5.1),
            (15.2, 10.6),
            (28.5, 18.6),
            (7.0, 6.8),
            (14.1, 21.2),
            (19.9, 29.9),
        ],
        _ => return None,
    })
}

/// Supplementary per-activity table: upper / lower / all for Kinect and Panoptic.
pub fn activity_row(method: &str, activity: &str) -> Option<PaperRow> {
    const S: &str = "supp. per-activity table";
    Some(match (MethodId::parse(method)?, activity) {
        (MethodId::Ours, "conversation") => row([14.8, 14.2, 14.4], [6.0, 12.9, 8.3], S),
        (MethodId::Ours, "hand_games") => row([15.6, 12.3, 14.3], [6.5, 12.2, 8.3], S),
        (MethodId::Ours, "throw_catch") => row([10.4, 7.5, 9.2], [5.1, 7.1, 5.7], S),
        (MethodId::Ours, "sports") => row([13.5, 20.9, 15.7], [9.8, 19.2, 12.9], S),
        (MethodId::OursNoOt, "conversation") => row([22.4, 18.2, 20.8], [12.5, 17.0, 13.8], S),
        (MethodId::OursNoOt, "hand_games") => row([21.7, 13.7, 18.8], [12.2, 16.4, 13.4], S),
        (MethodId::OursNoOt, "throw_catch") => row([15.2, 9.8, 13.2], [9.5, 10.6, 9.7], S),
        (MethodId::OursNoOt, "sports") => row([14.9, 22.2, 17.1], [12.8, 20.5, 15.2], S),
        _ => return None,
    })
}

/// Methods with a column in the supplementary per-activity table.
pub const ACTIVITY_METHODS: [&str; 2] = [MethodId::Ours.name(), MethodId::OursNoOt.name()];
