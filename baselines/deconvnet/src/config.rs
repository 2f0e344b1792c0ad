//! Configuration: two presets (`small`, `paper`) plus field overrides; unknown keys are errors.

use crate::error::DeconvError;
use serde::{Deserialize, Serialize};

/// Every knob of one DeconvNet run (the effective config is saved in the model card).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `small` or `paper`: the preset the other fields started from.
    pub preset: String,
    /// Frames are resized (aspect ratio not kept) to `input_size` x `input_size` RGB.
    pub input_size: usize,
    /// Stem: one `stem_kernel` x `stem_kernel` stride-2 convolution, BatchNorm, ReLU.
    pub stem_channels: usize,
    pub stem_kernel: usize,
    /// 2x2 stride-2 max pool after the stem (ResNet's pool is 3x3 stride 2; candle only
    /// differentiates pools whose kernel equals their stride).
    pub stem_pool: bool,
    /// Residual blocks per stage; the first stage has stride 1, every later stage stride 2.
    pub stage_blocks: Vec<usize>,
    /// Width of each stage (bottleneck blocks output 4x this).
    pub stage_channels: Vec<usize>,
    /// Bottleneck (ResNet-50) or basic (ResNet-18 style) blocks.
    pub bottleneck: bool,
    /// Deconvolution blocks (4x4, stride 2, BatchNorm, ReLU) and their filters.
    pub deconv_layers: usize,
    pub deconv_filters: usize,
    /// Head: 1x1 convolution to `head_channels`, average pool to a `head_grid` x `head_grid`
    /// grid, flatten, linear to 3J (standardised coordinates).
    pub head_channels: usize,
    pub head_grid: usize,
    pub epochs: usize,
    pub batch_size: usize,
    /// Adam learning rate, multiplied by `lr_factor` at each epoch in `lr_steps`.
    pub lr: f64,
    pub lr_steps: Vec<usize>,
    pub lr_factor: f64,
    /// Weight of the new batch statistics in the running BatchNorm statistics.
    pub bn_momentum: f64,
}

impl Config {
    /// ResNet-50, 256x256, three deconvolutions of 256 filters (Xiao et al.'s schedule:
    /// Adam 1e-3, 140 epochs, x0.1 at 90 and 120, batch 32).
    pub fn paper() -> Config {
        Config {
            preset: "paper".into(),
            input_size: 256,
            stem_channels: 64,
            stem_kernel: 7,
            stem_pool: true,
            stage_blocks: vec![3, 4, 6, 3],
            stage_channels: vec![64, 128, 256, 512],
            bottleneck: true,
            deconv_layers: 3,
            deconv_filters: 256,
            head_channels: 16,
            head_grid: 8,
            epochs: 140,
            batch_size: 32,
            lr: 1e-3,
            lr_steps: vec![90, 120],
            lr_factor: 0.1,
            bn_momentum: 0.1,
        }
    }

    /// A tiny ResNet (three basic blocks of 16/32/32 channels) on 64x64 frames, three
    /// deconvolutions of 16 filters, 6 epochs: small enough to train on a laptop CPU;
    /// `input_size: 32` quarters the pixels (`cargo bench -p you2me-deconvnet` times both).
    pub fn small() -> Config {
        Config {
            preset: "small".into(),
            input_size: 64,
            stem_channels: 16,
            stem_kernel: 3,
            stem_pool: true,
            stage_blocks: vec![1, 1, 1],
            stage_channels: vec![16, 32, 32],
            bottleneck: false,
            deconv_layers: 3,
            deconv_filters: 16,
            head_channels: 8,
            head_grid: 8,
            epochs: 6,
            batch_size: 16,
            lr: 2e-3,
            lr_steps: vec![4],
            lr_factor: 0.3,
            bn_momentum: 0.1,
        }
    }

    /// `None`/`null` = the small preset; otherwise an object with an optional `preset` and
    /// overrides of any other field.
    pub fn from_json(value: Option<&serde_json::Value>) -> Result<Config, DeconvError> {
        let obj = match value {
            None | Some(serde_json::Value::Null) => return Ok(Config::small()),
            Some(serde_json::Value::Object(m)) => m,
            Some(other) => {
                return Err(DeconvError::config(format!(
                    "expected a JSON object, got {other}"
                )))
            }
        };
        let base = match obj.get("preset") {
            None => Config::small(),
            Some(serde_json::Value::String(p)) if p == "small" => Config::small(),
            Some(serde_json::Value::String(p)) if p == "paper" => Config::paper(),
            Some(p) => {
                return Err(DeconvError::config(format!(
                    "preset {p} is not one of \"small\", \"paper\""
                )))
            }
        };
        let mut merged = match serde_json::to_value(&base) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => return Err(DeconvError::config("cannot serialise the preset")),
        };
        let known: Vec<String> = merged.keys().cloned().collect();
        for (k, v) in obj {
            if !merged.contains_key(k) {
                return Err(DeconvError::config(format!(
                    "unknown key {k:?} (known keys: {})",
                    known.join(", ")
                )));
            }
            merged.insert(k.clone(), v.clone());
        }
        let cfg: Config = serde_json::from_value(serde_json::Value::Object(merged))
            .map_err(|e| DeconvError::config(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Spatial size of the backbone's output.
    pub fn backbone_stride(&self) -> usize {
        2 * if self.stem_pool { 2 } else { 1 }
            * (1usize << self.stage_blocks.len().saturating_sub(1))
    }

    pub fn output_size(&self) -> usize {
        (self.input_size / self.backbone_stride()) << self.deconv_layers
    }

    pub fn validate(&self) -> Result<(), DeconvError> {
        let bad = |m: String| Err(DeconvError::config(m));
        if self.stage_blocks.is_empty() || self.stage_blocks.len() != self.stage_channels.len() {
            return bad(format!(
                "stage_blocks ({}) and stage_channels ({}) must be non-empty and of equal length",
                self.stage_blocks.len(),
                self.stage_channels.len()
            ));
        }
        if self.stage_blocks.contains(&0) || self.stage_channels.contains(&0) {
            return bad("stage_blocks and stage_channels must be positive".into());
        }
        for (k, v) in [
            ("input_size", self.input_size),
            ("stem_channels", self.stem_channels),
            ("deconv_filters", self.deconv_filters),
            ("head_channels", self.head_channels),
            ("head_grid", self.head_grid),
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
        ] {
            if v == 0 {
                return bad(format!("{k} must be positive"));
            }
        }
        if self.stem_kernel.is_multiple_of(2) {
            return bad(format!("stem_kernel must be odd, got {}", self.stem_kernel));
        }
        if self.input_size > 4096 || self.deconv_layers > 6 {
            return bad("input_size must be at most 4096 and deconv_layers at most 6".into());
        }
        let s = self.backbone_stride();
        if !self.input_size.is_multiple_of(s) {
            return bad(format!(
                "input_size {} must be a multiple of the backbone stride {s}",
                self.input_size
            ));
        }
        let out = self.output_size();
        if !out.is_multiple_of(self.head_grid) {
            return bad(format!(
                "head_grid {} must divide the deconvolution output size {out}",
                self.head_grid
            ));
        }
        let positive = |v: f64| v > 0.0 && v.is_finite();
        if !(positive(self.lr) && positive(self.lr_factor)) {
            return bad("lr and lr_factor must be positive".into());
        }
        if !(self.bn_momentum > 0.0 && self.bn_momentum <= 1.0) {
            return bad(format!(
                "bn_momentum must be in (0, 1], got {}",
                self.bn_momentum
            ));
        }
        Ok(())
    }

    pub fn lr_at(&self, epoch: usize) -> f64 {
        let drops = self.lr_steps.iter().filter(|&&s| epoch >= s).count() as i32;
        self.lr * self.lr_factor.powi(drops)
    }

    /// The config with `epochs` blanked: a checkpoint resumes when only the epoch count changed.
    pub(crate) fn resume_key(&self) -> serde_json::Value {
        let mut c = self.clone();
        c.epochs = 0;
        serde_json::to_value(c).unwrap_or_default()
    }
}
