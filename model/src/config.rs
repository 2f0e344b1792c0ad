//! Training configuration: two presets (`paper`, `small`) and JSON overrides.
//!
//! A config value is an object whose optional `preset` key picks the starting point (default
//! `paper`); every other key overrides one field. Unknown keys are errors, since a misspelt key
//! would otherwise be silently ignored.

use crate::error::ModelError;
use serde::{Deserialize, Serialize};

/// Where o_t comes from during training (and so which o_t the model consumes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OtInput {
    /// The interactee's OpenPose BODY_25 keypoints, 50 numbers in [0, 1] (the paper's o_t).
    Openpose,
    /// The interactee's 3D ground truth, 3J numbers (paper Table 3, "GT 3D").
    Gt3d,
    /// The same OpenPose keypoints re-expressed (not the paper's; an option for the o_t
    /// experiments): each keypoint relative to the interactee's own neck and divided by its
    /// neck-to-mid-hip length, then the neck's image position and that length
    /// ([`crate::features::CENTRED_DIM`] numbers). Nothing is dropped, but the wearer's chest
    /// camera turning or leaning, which moves every raw keypoint alike, now moves only the
    /// last three numbers, so the interactee's own pose is read without that nuisance.
    OpenposeCentred,
    /// The centred keypoints alone (the first [`crate::features::OPENPOSE_DIM`] numbers of
    /// `openpose_centred`): the interactee's articulation, without where it stands in the
    /// image. Where the interactee appears tells how the wearer's chest is turned and leaned,
    /// which is the wearer's own pose whatever the interaction; without it, o_t carries the
    /// interaction only (the control of the o_t ablation on coupling-0 data).
    OpenposeArticulation,
    /// The interactee's 3D pose estimated from the keypoints (3J numbers, the frame of
    /// `gt3d`): a ridge regression from the centred keypoints and their visibility, fitted on
    /// the training split's interactee ground truth ([`crate::lift`]). Free of the viewing
    /// angle by construction, so the interaction is what it can add; test frames need only
    /// their keypoints.
    OpenposeLifted,
}

impl OtInput {
    /// Whether the input is computed from the 2D keypoints (and so takes the OpenPose source).
    pub fn is_keypoints(self) -> bool {
        matches!(
            self,
            OtInput::Openpose
                | OtInput::OpenposeCentred
                | OtInput::OpenposeArticulation
                | OtInput::OpenposeLifted
        )
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The preset the other values started from (informational once resolved).
    pub preset: String,
    /// E: size of the scene embedding x_t and of the pose embedding z_t.
    pub embed: usize,
    /// D: LSTM hidden size (both layers).
    pub hidden: usize,
    /// K_upp: upper-body clusters.
    pub k_upper: usize,
    /// K_bot: lower-body clusters.
    pub k_lower: usize,
    /// K of `ours-single` (full-body clusters).
    pub k_single: usize,
    /// Lloyd iterations of the k-means quantisation (cap).
    pub kmeans_iters: usize,
    /// W: training window length in frames.
    pub window: usize,
    /// Distance between window ends (the official loader uses 32).
    pub window_step: usize,
    /// B: windows per batch.
    pub batch: usize,
    pub epochs: usize,
    /// Adam learning rate for the first half of the epochs.
    pub lr: f64,
    /// Adam learning rate for the second half.
    pub lr_late: f64,
    pub adam_beta1: f64,
    pub adam_beta2: f64,
    pub adam_eps: f64,
    /// Clip the global gradient norm to this value (0 = no clipping). The paper does not say;
    /// clipping keeps long-window LSTM training from an occasional exploding step.
    pub clip_grad_norm: f64,
    /// Momentum of the batch-norm running statistics (PyTorch convention).
    pub bn_momentum: f64,
    pub bn_eps: f64,
    /// Which interactee input the model is trained on.
    pub ot_input: OtInput,
    /// Probability that a training frame's previous-frame input (z_t) is the label of a
    /// random frame of the same sequence instead of the true previous one. The paper trains
    /// with pure teacher forcing (0). Above 0, the network cannot lean on copying z_t, which at
    /// test time is its own, possibly wrong, previous output, and has to read m_t, o_t and
    /// x_t: a cheap stand-in for scheduled sampling.
    #[serde(default)]
    pub prev_noise: f64,
    /// Whether the previous frame's pose is fed back as z_t (the paper: the true previous
    /// cluster in training, the network's own previous output at test time). `false`: z_t is
    /// the average training pose's cluster (coordinates) at every frame, in training and at
    /// test time, a constant the network cannot read anything from, so it reads m_t, o_t and
    /// x_t only. The released training code's forward leaves the pose embedding out too, but
    /// its LSTM is built for it and its sampler feeds it back, so that code cannot run as
    /// released and no model of it exists; not the paper's text, so a named variant. Written
    /// only when `false`.
    #[serde(default = "yes", skip_serializing_if = "is_yes")]
    pub pose_feedback: bool,
    /// The pose a classification network outputs at test time. `false` (the paper): the
    /// argmax cluster's centroid. `true`: the mean of the centroids weighted by the network's
    /// softmax, the pose that the network's own probabilities expect. Where the inputs leave
    /// several clusters likely, the argmax commits to one of them and pays the distance to the
    /// others; the mean does not (the argument that puts Stand ahead of MotionGraph). The
    /// argmax is still what is fed back, and training is unchanged, so a run with it trains
    /// the same networks as one without. A variant of our own; written only when `true`.
    #[serde(default, skip_serializing_if = "is_no")]
    pub expected_pose: bool,
    /// Where a training frame's previous-pose input z_t comes from. `false` (`methods.md`'s
    /// reading of the paper): teacher forcing, the true previous cluster. `true`: the
    /// network's own previous output, as at test time. Before each step every window of the
    /// batch is decoded with the current weights (batch norm with its running statistics, as
    /// at test time), and frame t > 0 of the window gets the argmax cluster (regression: the
    /// coordinates) of frame t - 1; a window's first frame keeps its true previous label. The
    /// argmax has no gradient, so the step's gradient is that of the network fed these
    /// inputs. The paper feeds the predicted cluster back "at test time" and defines the
    /// training input as the wearer's true previous pose, so this is a named variant of our
    /// own. Written only when `true`.
    #[serde(default, skip_serializing_if = "is_no")]
    pub own_feedback: bool,
}

/// Serde helpers of flags that default to `true` and are written only when `false`.
pub(crate) fn yes() -> bool {
    true
}

pub(crate) fn is_yes(v: &bool) -> bool {
    *v
}

pub(crate) fn is_no(v: &bool) -> bool {
    !*v
}

impl Config {
    /// The paper's setting (Sec. 4 and the supplement).
    pub fn paper() -> Config {
        Config {
            preset: "paper".into(),
            embed: 256,
            hidden: 512,
            k_upper: 700,
            k_lower: 100,
            k_single: 500,
            kmeans_iters: 100,
            window: 512,
            window_step: 32,
            batch: 32,
            epochs: 20,
            lr: 1e-3,
            lr_late: 1e-4,
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            adam_eps: 1e-8,
            clip_grad_norm: 5.0,
            bn_momentum: 0.1,
            bn_eps: 1e-5,
            ot_input: OtInput::Openpose,
            prev_noise: 0.0,
            pose_feedback: true,
            expected_pose: false,
            own_feedback: false,
        }
    }

    /// A setting that trains in well under a minute per method on ~3000 frames and 2 cores,
    /// for the demo and CI.
    pub fn small() -> Config {
        Config {
            preset: "small".into(),
            embed: 32,
            hidden: 64,
            k_upper: 64,
            k_lower: 16,
            k_single: 64,
            kmeans_iters: 50,
            window: 64,
            window_step: 32,
            batch: 8,
            epochs: 8,
            lr: 3e-3,
            lr_late: 3e-4,
            ..Config::paper()
        }
    }

    pub fn preset(name: &str) -> Option<Config> {
        match name {
            "paper" => Some(Config::paper()),
            "small" => Some(Config::small()),
            _ => None,
        }
    }

    /// Resolve a config value: `None`/`null` = the paper preset; an object = its `preset`
    /// (default `paper`) with the other keys overriding.
    pub fn from_json(
        method: &str,
        value: Option<&serde_json::Value>,
    ) -> Result<Config, ModelError> {
        let obj = match value {
            None | Some(serde_json::Value::Null) => serde_json::Map::new(),
            Some(serde_json::Value::Object(o)) => o.clone(),
            Some(other) => {
                return Err(ModelError::config(
                    method,
                    format!("expected a JSON object, got {other}"),
                ));
            }
        };
        let preset = match obj.get("preset") {
            None => "paper".to_string(),
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(other) => {
                return Err(ModelError::config(
                    method,
                    format!("`preset` must be a string, got {other}"),
                ))
            }
        };
        let base = Config::preset(&preset).ok_or_else(|| {
            ModelError::config(
                method,
                format!("unknown preset {preset:?}; use \"paper\" or \"small\""),
            )
        })?;
        let mut merged = match serde_json::to_value(&base) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => {
                return Err(ModelError::config(
                    method,
                    "internal: preset did not serialise to an object",
                ))
            }
        };
        for (k, v) in obj {
            merged.insert(k, v);
        }
        let cfg: Config = serde_json::from_value(serde_json::Value::Object(merged))
            .map_err(|e| ModelError::config(method, e.to_string()))?;
        cfg.validate(method)?;
        Ok(cfg)
    }

    pub fn validate(&self, method: &str) -> Result<(), ModelError> {
        let positive = [
            ("embed", self.embed),
            ("hidden", self.hidden),
            ("k_upper", self.k_upper),
            ("k_lower", self.k_lower),
            ("k_single", self.k_single),
            ("window", self.window),
            ("window_step", self.window_step),
            ("batch", self.batch),
            ("epochs", self.epochs),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(ModelError::config(
                    method,
                    format!("`{name}` must be at least 1"),
                ));
            }
        }
        let finite_pos = [
            ("lr", self.lr),
            ("lr_late", self.lr_late),
            ("adam_eps", self.adam_eps),
            ("bn_eps", self.bn_eps),
        ];
        for (name, v) in finite_pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ModelError::config(
                    method,
                    format!("`{name}` must be a positive number, got {v}"),
                ));
            }
        }
        for (name, v) in [
            ("adam_beta1", self.adam_beta1),
            ("adam_beta2", self.adam_beta2),
            ("bn_momentum", self.bn_momentum),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(ModelError::config(
                    method,
                    format!("`{name}` must be in [0, 1), got {v}"),
                ));
            }
        }
        if !(self.prev_noise.is_finite() && (0.0..=1.0).contains(&self.prev_noise)) {
            return Err(ModelError::config(
                method,
                format!("`prev_noise` must be in [0, 1], got {}", self.prev_noise),
            ));
        }
        if self.prev_noise > 0.0 && !self.pose_feedback {
            return Err(ModelError::config(
                method,
                "`prev_noise` perturbs the fed-back pose, which `\"pose_feedback\": false` removes; \
                 set one of them",
            ));
        }
        if self.own_feedback && (self.prev_noise > 0.0 || !self.pose_feedback) {
            return Err(ModelError::config(
                method,
                "`own_feedback` feeds the network's own previous output back in training; \
                 `prev_noise` and `\"pose_feedback\": false` replace that input, set one of them",
            ));
        }
        if self.expected_pose && method == "ours-regression" {
            return Err(ModelError::config(
                method,
                "`expected_pose` weighs pose clusters; a regression network has none",
            ));
        }
        if !(self.clip_grad_norm.is_finite() && self.clip_grad_norm >= 0.0) {
            return Err(ModelError::config(
                method,
                format!("`clip_grad_norm` must be >= 0, got {}", self.clip_grad_norm),
            ));
        }
        Ok(())
    }

    /// Epochs run at `lr`; the rest run at `lr_late` (the paper: 10 of 20).
    pub fn early_epochs(&self) -> usize {
        self.epochs.div_ceil(2)
    }

    pub fn lr_at(&self, epoch: usize) -> f64 {
        if epoch < self.early_epochs() {
            self.lr
        } else {
            self.lr_late
        }
    }

    /// Everything that changes what a completed epoch computes; `epochs` is left out so that
    /// a run can be extended (the per-epoch learning rates are checked separately).
    pub(crate) fn resume_key(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        if let Some(o) = v.as_object_mut() {
            o.remove("epochs");
            o.remove("preset");
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_feedback_is_written_only_when_on_and_excludes_other_feedback() {
        let paper = serde_json::to_value(Config::paper()).unwrap();
        assert!(paper.get("own_feedback").is_none());
        let on =
            Config::from_json("ours", Some(&serde_json::json!({"own_feedback": true}))).unwrap();
        assert!(on.own_feedback);
        assert_eq!(serde_json::to_value(&on).unwrap()["own_feedback"], true);
        for clash in [
            serde_json::json!({"own_feedback": true, "prev_noise": 0.3}),
            serde_json::json!({"own_feedback": true, "pose_feedback": false}),
        ] {
            let err = Config::from_json("ours", Some(&clash))
                .unwrap_err()
                .to_string();
            assert!(err.contains("own_feedback"), "{err}");
        }
    }

    #[test]
    fn presets_overrides_and_errors() {
        let c = Config::from_json("ours", None).unwrap();
        assert_eq!(c, Config::paper());
        assert_eq!(
            (c.embed, c.hidden, c.k_upper, c.k_lower, c.window, c.batch, c.epochs),
            (256, 512, 700, 100, 512, 32, 20)
        );
        assert_eq!(c.early_epochs(), 10);
        assert_eq!(c.lr_at(9), 1e-3);
        assert_eq!(c.lr_at(10), 1e-4);
        let s = Config::from_json(
            "ours",
            Some(&serde_json::json!({"preset": "small", "epochs": 3, "ot_input": "gt3d"})),
        )
        .unwrap();
        assert_eq!(s.hidden, 64);
        assert_eq!(s.epochs, 3);
        assert_eq!(s.ot_input, OtInput::Gt3d);
        for (name, input) in [
            ("openpose_centred", OtInput::OpenposeCentred),
            ("openpose_articulation", OtInput::OpenposeArticulation),
            ("openpose_lifted", OtInput::OpenposeLifted),
        ] {
            let c =
                Config::from_json("ours", Some(&serde_json::json!({"ot_input": name}))).unwrap();
            assert_eq!(c.ot_input, input);
            assert!(input.is_keypoints());
        }
        let bad = Config::from_json("ours", Some(&serde_json::json!({"hiden": 3})))
            .unwrap_err()
            .to_string();
        assert!(bad.contains("hiden"), "{bad}");
        assert!(Config::from_json("ours", Some(&serde_json::json!({"preset": "huge"}))).is_err());
        assert!(Config::from_json("ours", Some(&serde_json::json!({"batch": 0}))).is_err());
        assert!(Config::from_json("ours", Some(&serde_json::json!([1]))).is_err());
        assert!(Config::from_json("ours", Some(&serde_json::json!({"prev_noise": 1.5}))).is_err());
        assert_eq!(
            Config::from_json("ours", Some(&serde_json::json!({"prev_noise": 0.25})))
                .unwrap()
                .prev_noise,
            0.25
        );
        // configs written before prev_noise existed still read, as pure teacher forcing
        let mut old = serde_json::to_value(Config::small()).unwrap();
        old.as_object_mut().unwrap().remove("prev_noise");
        assert_eq!(
            serde_json::from_value::<Config>(old).unwrap().prev_noise,
            0.0
        );
        // pose feedback: on by default and then not written (configs and model cards of the
        // paper's model stay as they were); off is written, and excludes prev_noise
        let paper = serde_json::to_value(Config::small()).unwrap();
        assert!(paper.get("pose_feedback").is_none());
        assert!(
            serde_json::from_value::<Config>(paper)
                .unwrap()
                .pose_feedback
        );
        let off =
            Config::from_json("ours", Some(&serde_json::json!({"pose_feedback": false}))).unwrap();
        assert!(!off.pose_feedback);
        assert_eq!(
            serde_json::to_value(&off).unwrap()["pose_feedback"],
            serde_json::json!(false)
        );
        assert_ne!(off.resume_key(), Config::paper().resume_key());
        assert!(Config::from_json(
            "ours",
            Some(&serde_json::json!({"pose_feedback": false, "prev_noise": 0.3}))
        )
        .is_err());
        // the expected pose: off by default and then not written; on is written, and a
        // regression network (no clusters to weigh) refuses it
        let plain = serde_json::to_value(Config::small()).unwrap();
        assert!(plain.get("expected_pose").is_none());
        let soft =
            Config::from_json("ours", Some(&serde_json::json!({"expected_pose": true}))).unwrap();
        assert!(soft.expected_pose);
        assert_eq!(
            serde_json::to_value(&soft).unwrap()["expected_pose"],
            serde_json::json!(true)
        );
        assert!(Config::from_json(
            "ours-regression",
            Some(&serde_json::json!({"expected_pose": true}))
        )
        .is_err());
        // epochs do not change the resume key; anything else does
        let a = Config {
            epochs: 1,
            ..Config::small()
        };
        let b = Config {
            epochs: 2,
            ..Config::small()
        };
        assert_eq!(a.resume_key(), b.resume_key());
        assert_ne!(
            a.resume_key(),
            Config {
                hidden: 65,
                ..a.clone()
            }
            .resume_key()
        );
    }
}
