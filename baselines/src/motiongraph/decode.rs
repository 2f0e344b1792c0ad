//! Decoding a motion graph as the frames arrive, in bounded memory.
//!
//! Every stage of the decode needs only a bounded look-ahead: a frame's motion feature needs
//! the `window` frames after it, the motion sit cue `sit_window` frames more (the scene cue
//! `scene_smooth`), and the Viterbi path through a frame is known for good once every path
//! the beam keeps descends from one node of that frame. [`GraphDecoder`] advances each stage
//! as frames come and hands out a frame's node as soon as it is settled, so memory holds the
//! look-ahead and the unsettled stretch of the beam, not the sequence.
//!
//! The numbers are those of a decode of the whole sequence at once, bit for bit, however the
//! frames are grouped: prefix sums are accumulated in frame order, the per-frame work does not
//! depend on the grouping, and a settled frame cannot change. The one exception is bounded
//! on purpose: if the beam's paths stay apart for [`MAX_UNSETTLED`] frames, the best path's
//! older half is committed and the paths that left it are dropped (fixed-lag decoding). That
//! rule is applied at the same frames whatever the grouping, so it too gives one answer per
//! sequence.

use super::{window_bounds, GraphPart, Quantisation, Unary, M_DIM, P_SIT_FLOOR};
use crate::error::MethodError;
use crate::linalg::{mean_joint_dist, sigmoid, sq_dist, Logistic, Pca, TopK};
use rayon::prelude::*;
use std::collections::VecDeque;
use you2me_core::format::SequenceData;

/// Frames taken in before the stages move on, so that a large block's temporaries (270
/// numbers a frame before projection) stay small.
const ADVANCE_EVERY: usize = 64;
/// The beam's paths are checked for a common ancestor every this many frames.
const SETTLE_EVERY: usize = 32;
/// At most this many frames wait for the beam's paths to meet (about 6.5 MB of back-pointers
/// with the default beam of 200); see the module doc.
pub(crate) const MAX_UNSETTLED: usize = 4096;

/// Sums of a stream of rows over the windows `[i - half, i + half]` (clipped to the stream),
/// as differences of prefix sums accumulated in row order. Only the prefix rows that a window
/// still due needs are kept: `2 * half + 2` rows at most.
struct WindowSums {
    dim: usize,
    half: usize,
    /// Prefix rows `base ..= rows`, one after the other.
    pre: VecDeque<f64>,
    base: usize,
    rows: usize,
    /// Centre of the next window to hand out.
    next: usize,
}

impl WindowSums {
    fn new(dim: usize, half: usize) -> Self {
        WindowSums {
            dim,
            half,
            pre: std::iter::repeat_n(0.0, dim).collect(),
            base: 0,
            rows: 0,
            next: 0,
        }
    }

    fn push(&mut self, x: &[f64]) {
        let last = self.pre.len() - self.dim;
        for (d, &v) in x.iter().enumerate().take(self.dim) {
            let s = self.pre[last + d] + v;
            self.pre.push_back(s);
        }
        self.rows += 1;
    }

    /// The sums of the next window into `out`, with its centre and its number of rows. Before
    /// the stream has `ended`, a window is due once its last row has come.
    fn take(&mut self, ended: bool, out: &mut [f64]) -> Option<(usize, usize)> {
        let i = self.next;
        if i >= self.rows || (!ended && i + self.half + 1 > self.rows) {
            return None;
        }
        // Before the end `i + half + 1 <= rows`, so clipping at `rows` clips nothing the
        // sequence's length would not.
        let (a, b) = window_bounds(i, self.rows, self.half);
        let (pa, pb) = ((a - self.base) * self.dim, (b - self.base) * self.dim);
        for (d, o) in out.iter_mut().enumerate().take(self.dim) {
            *o = self.pre[pb + d] - self.pre[pa + d];
        }
        self.next += 1;
        let keep_from = self.next.saturating_sub(self.half);
        while self.base < keep_from {
            self.pre.drain(..self.dim);
            self.base += 1;
        }
        Some((i, b - a))
    }
}

/// Where p(sit) comes from, chosen at the sequence's first frame.
enum Cue<'a> {
    Constant(f64),
    /// Logistic regression on the scene feature, logits averaged over a window.
    Scene {
        dim: usize,
        model: &'a Logistic,
        sums: WindowSums,
    },
    /// Logistic regression on window means of the projected motion features and their squares.
    Motion {
        model: &'a Logistic,
        sums: WindowSums,
    },
    Uninformed,
}

fn clamp_p(p: f64) -> f64 {
    p.clamp(P_SIT_FLOOR, 1.0 - P_SIT_FLOOR)
}

/// A streaming decode of one sequence (see the module doc).
pub(crate) struct GraphDecoder<'a> {
    g: &'a GraphPart,
    sequence: String,
    received: usize,
    /// Standardised homography rows waiting for their window mean.
    z: VecDeque<Vec<f64>>,
    z_sums: WindowSums,
    cue: Option<Cue<'a>>,
    /// Feature neighbours of the frames waiting for their p(sit), and the p(sit) of frames
    /// waiting for their neighbours; the Viterbi search takes a frame once it has both.
    neighbours: VecDeque<Vec<(f64, u32)>>,
    p_sit: VecDeque<f64>,
    viterbi: Viterbi,
}

impl<'a> GraphDecoder<'a> {
    pub(crate) fn new(g: &'a GraphPart) -> Self {
        GraphDecoder {
            g,
            sequence: String::new(),
            received: 0,
            z: VecDeque::new(),
            z_sums: WindowSums::new(M_DIM, g.fs.window),
            cue: None,
            neighbours: VecDeque::new(),
            p_sit: VecDeque::new(),
            viterbi: Viterbi::new(g.n, MAX_UNSETTLED),
        }
    }

    #[cfg(test)]
    fn with_max_unsettled(g: &'a GraphPart, max_unsettled: usize) -> Self {
        let mut d = GraphDecoder::new(g);
        d.viterbi = Viterbi::new(g.n, max_unsettled);
        d
    }

    /// Frames of `block` (the next ones of the sequence) in; out the nodes of the frames
    /// settled since the last call, in frame order.
    pub(crate) fn push(&mut self, block: &SequenceData) -> Result<Vec<u32>, MethodError> {
        self.sequence.clone_from(&block.meta.sequence);
        if block.first_frame != self.received {
            return Err(MethodError::sequence(
                &self.sequence,
                format!(
                    "block starts at frame {} where frame {} was due",
                    block.first_frame + 1,
                    self.received + 1
                ),
            ));
        }
        if block.homography.len() != block.frames() {
            return Err(MethodError::sequence(
                &self.sequence,
                format!(
                    "{} homography stacks for {} frames (from frame {})",
                    block.homography.len(),
                    block.frames(),
                    block.first_frame + 1
                ),
            ));
        }
        if block.frames() > 0 && self.cue.is_none() {
            self.cue = Some(self.choose_cue(block));
        }
        let mut out = Vec::new();
        for (i, h) in block.homography.iter().enumerate() {
            let frame = block.first_frame + i;
            if i > 0 && i % ADVANCE_EVERY == 0 {
                out.extend(self.advance(false)?);
            }
            if h.len() != M_DIM {
                return Err(MethodError::frame(
                    &self.sequence,
                    frame,
                    format!("homography stack has {} values, expected {M_DIM}", h.len()),
                ));
            }
            let z = self.g.fs.standardise_row(h);
            self.z_sums.push(&z);
            self.z.push_back(z);
            match &mut self.cue {
                Some(Cue::Scene { dim, model, sums }) => {
                    let row = block
                        .scene
                        .as_ref()
                        .and_then(|s| s.get(i))
                        .filter(|r| r.len() == *dim)
                        .ok_or_else(|| {
                            MethodError::frame(
                                &self.sequence,
                                frame,
                                format!(
                                    "no scene feature of {dim} values, which earlier frames had"
                                ),
                            )
                        })?;
                    let x: Vec<f64> = row.iter().map(|&v| v as f64).collect();
                    sums.push(&[model.logit(&x)]);
                }
                Some(Cue::Constant(c)) => self.p_sit.push_back(clamp_p(*c)),
                Some(Cue::Uninformed) => self.p_sit.push_back(0.5),
                Some(Cue::Motion { .. }) | None => {}
            }
            self.received += 1;
        }
        out.extend(self.advance(false)?);
        Ok(out)
    }

    /// After the last block: the nodes of the frames not handed out yet.
    pub(crate) fn finish(&mut self) -> Result<Vec<u32>, MethodError> {
        let mut out = self.advance(true)?;
        out.extend(self.viterbi.finish(&self.sequence)?);
        Ok(out)
    }

    fn choose_cue(&self, block: &SequenceData) -> Cue<'a> {
        let sitm = &self.g.sitm;
        if let Some(c) = sitm.constant {
            return Cue::Constant(c);
        }
        if let Some((dim, model)) = &sitm.from_scene {
            if block
                .scene
                .as_ref()
                .is_some_and(|s| s.len() == block.frames() && s.iter().all(|r| r.len() == *dim))
            {
                return Cue::Scene {
                    dim: *dim,
                    model,
                    sums: WindowSums::new(1, sitm.scene_smooth),
                };
            }
        }
        match &sitm.from_motion {
            Some(model) => Cue::Motion {
                model,
                sums: WindowSums::new(2 * self.g.fs.d, sitm.sit_window),
            },
            None => Cue::Uninformed,
        }
    }

    /// Moves every stage on as far as the frames received allow (all the way once `ended`).
    fn advance(&mut self, ended: bool) -> Result<Vec<u32>, MethodError> {
        let fs = &self.g.fs;
        let d = fs.d;
        // Motion features of the frames whose window is complete.
        let mut raw = Vec::new();
        let mut sums = vec![0.0; M_DIM];
        while let Some((_, n)) = self.z_sums.take(ended, &mut sums) {
            let Some(z) = self.z.pop_front() else {
                return Err(MethodError::sequence(
                    &self.sequence,
                    "internal error: motion window without its frame",
                ));
            };
            let inv = 1.0 / n as f64;
            let mut row = z;
            row.extend(sums.iter().map(|s| s * inv));
            raw.push(row);
        }
        let y: Vec<Vec<f64>> = raw
            .par_iter()
            .map(|row| {
                let mut out = vec![0.0; d];
                Pca::project_into(&fs.pca_mean, &fs.pca_axes, d, row, &mut out);
                out
            })
            .collect();
        drop(raw);
        let knn = self.g.cfg.knn.min(self.g.n);
        let found: Vec<Vec<(f64, u32)>> = y
            .par_iter()
            .map(|q| {
                let mut top = TopK::new(knn);
                for (i, f) in self.g.node_feat.chunks_exact(d.max(1)).enumerate() {
                    let dd = sq_dist(q, f);
                    if dd <= top.worst() {
                        top.push(dd, i as u32);
                    }
                }
                top.into_sorted()
            })
            .collect();
        self.neighbours.extend(found);
        // p(sit) of the frames whose cue window is complete.
        match &mut self.cue {
            Some(Cue::Scene { sums, .. }) => {
                let mut s = [0.0];
                while let Some((_, n)) = sums.take(ended, &mut s) {
                    self.p_sit.push_back(clamp_p(sigmoid(s[0] / n as f64)));
                }
            }
            Some(Cue::Motion { model, sums }) => {
                let mut yy = vec![0.0; 2 * d];
                let mut stats = vec![0.0; 2 * d];
                for q in &y {
                    yy[..d].copy_from_slice(q);
                    for (o, &v) in yy[d..].iter_mut().zip(q) {
                        *o = v * v;
                    }
                    sums.push(&yy);
                }
                while let Some((_, n)) = sums.take(ended, &mut stats) {
                    let inv = 1.0 / n as f64;
                    for s in &mut stats {
                        *s *= inv;
                    }
                    self.p_sit.push_back(clamp_p(sigmoid(model.logit(&stats))));
                }
            }
            Some(Cue::Constant(_) | Cue::Uninformed) | None => {}
        }
        // The beam search over every frame that has both.
        let eps = self.g.cfg.smoothing;
        while !self.neighbours.is_empty() && !self.p_sit.is_empty() {
            let (Some(nb), Some(ps)) = (self.neighbours.pop_front(), self.p_sit.pop_front()) else {
                break;
            };
            let cost = frame_cost(self.g, &nb, ps, eps);
            self.viterbi.step(self.g, &nb, &cost, &self.sequence)?;
        }
        Ok(self.viterbi.take_settled())
    }
}

/// A frame's cost of each node: -log p(cluster) (upper plus lower for `motiongraph2`) and
/// the weighted -log p of the node's sit state.
struct FrameCost {
    main: Unary,
    lower: Option<Unary>,
    sit: f64,
    stand: f64,
}

impl FrameCost {
    #[inline]
    fn of(&self, g: &GraphPart, node: usize) -> f64 {
        let mut c = self.main.cost(g.labels[node]);
        if let Some(l) = &self.lower {
            c += l.cost(g.labels_lower[node]);
        }
        c + if g.sit[node] { self.sit } else { self.stand }
    }
}

/// The per-frame costs of a frame from its feature neighbours' votes and its p(sit).
fn frame_cost(g: &GraphPart, nb: &[(f64, u32)], ps: f64, eps: f64) -> FrameCost {
    let h2 = nb.last().map(|x| x.0).unwrap_or(0.0).max(1e-12);
    let w: Vec<f64> = nb.iter().map(|x| (-x.0 / h2).exp()).collect();
    let votes = |lab: &[u32]| -> Vec<(u32, f64)> {
        nb.iter()
            .zip(&w)
            .map(|(x, &w)| (lab[x.1 as usize], w))
            .collect()
    };
    let main = Unary::from_votes(&votes(&g.labels), g.k, eps);
    let lower = match g.quant {
        Quantisation::Full => None,
        Quantisation::Split => Some(Unary::from_votes(&votes(&g.labels_lower), g.k_lower, eps)),
    };
    let sit_weight = g.cfg.sit_weight;
    FrameCost {
        main,
        lower,
        sit: -sit_weight * ps.ln(),
        stand: -sit_weight * (1.0 - ps).ln(),
    }
}

/// The beam Viterbi search. Level `l` of `back` holds, for each path kept at frame
/// `settled_frames + l`, its node and its place among the previous frame's paths.
struct Viterbi {
    /// `slot[node]`: the node's place among this frame's candidates.
    slot: Vec<u32>,
    cur: Vec<(f64, u32)>,
    cand: Vec<(f64, u32, u32)>,
    back: VecDeque<Vec<(u32, u32)>>,
    frames: usize,
    settled: Vec<u32>,
    /// [`MAX_UNSETTLED`], smaller in tests.
    max_unsettled: usize,
    /// The most frames that waited at once, and how many fixed-lag decisions were taken.
    longest: usize,
    commits: usize,
}

impl Viterbi {
    fn new(nodes: usize, max_unsettled: usize) -> Self {
        Viterbi {
            slot: vec![u32::MAX; nodes],
            cur: Vec::new(),
            cand: Vec::new(),
            back: VecDeque::new(),
            frames: 0,
            settled: Vec::new(),
            max_unsettled: max_unsettled.max(2),
            longest: 0,
            commits: 0,
        }
    }

    /// Keeps the `beam` cheapest candidates (ties: the smaller node) and frees their slots.
    fn prune(cand: &mut Vec<(f64, u32, u32)>, slot: &mut [u32], beam: usize) {
        for e in cand.iter() {
            slot[e.1 as usize] = u32::MAX;
        }
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        cand.truncate(beam);
    }

    fn relax(cand: &mut Vec<(f64, u32, u32)>, slot: &mut [u32], node: usize, cost: f64, from: u32) {
        let s = slot[node];
        if s == u32::MAX {
            slot[node] = cand.len() as u32;
            cand.push((cost, node as u32, from));
        } else {
            let e = &mut cand[s as usize];
            if cost < e.0 || (cost == e.0 && from < e.2) {
                e.0 = cost;
                e.2 = from;
            }
        }
    }

    /// One frame: its feature neighbours `nb` and its costs.
    fn step(
        &mut self,
        g: &GraphPart,
        nb: &[(f64, u32)],
        cost: &FrameCost,
        sequence: &str,
    ) -> Result<(), MethodError> {
        let cfg = &g.cfg;
        let jump = |dist: f64| cfg.lambda * (cfg.alpha + cfg.beta * dist);
        let (cand, slot) = (&mut self.cand, &mut self.slot);
        cand.clear();
        if self.frames == 0 {
            for &(_, node) in nb {
                cand.push((cost.of(g, node as usize), node, u32::MAX));
            }
            Self::prune(cand, slot, cfg.beam);
        } else {
            for (i, &(c, f)) in self.cur.iter().enumerate() {
                let f = f as usize;
                if g.has_next[f] {
                    Self::relax(cand, slot, f + 1, c, i as u32);
                }
                let a = g.anchor(f);
                let (lo, hi) = (g.jump_off[a] as usize, g.jump_off[a + 1] as usize);
                for (&to, &dist) in g.jump_idx[lo..hi].iter().zip(&g.jump_dist[lo..hi]) {
                    Self::relax(cand, slot, to as usize, c + jump(dist), i as u32);
                }
            }
            let sources = cfg.feature_jump_sources.min(self.cur.len());
            for &(_, to) in nb {
                let to = to as usize;
                let mut best = (f64::INFINITY, u32::MAX);
                for (i, &(c, f)) in self.cur[..sources].iter().enumerate() {
                    let a = g.anchor(f as usize);
                    let c = if a == to && g.has_next[f as usize] {
                        c
                    } else {
                        c + jump(mean_joint_dist(g.pose(a), g.pose(to)))
                    };
                    if c < best.0 {
                        best = (c, i as u32);
                    }
                }
                if best.1 != u32::MAX {
                    Self::relax(cand, slot, to, best.0, best.1);
                }
            }
            for e in cand.iter_mut() {
                e.0 += cost.of(g, e.1 as usize);
            }
            Self::prune(cand, slot, cfg.beam);
            if cand.is_empty() {
                // Cannot happen (every beam entry has at least its feature neighbours), but a
                // defensive restart beats an index panic.
                for &(_, node) in nb {
                    cand.push((cost.of(g, node as usize), node, 0));
                }
                Self::prune(cand, slot, cfg.beam);
            }
        }
        self.cur.clear();
        self.cur.extend(cand.iter().map(|e| (e.0, e.1)));
        self.back
            .push_back(cand.iter().map(|e| (e.1, e.2)).collect());
        self.frames += 1;
        self.longest = self.longest.max(self.back.len());
        if self.frames.is_multiple_of(SETTLE_EVERY) || self.back.len() >= self.max_unsettled {
            self.settle(sequence)?;
        }
        if self.back.len() >= self.max_unsettled {
            self.commit_best(sequence)?;
        }
        Ok(())
    }

    /// Hands out the frames through which every kept path passes by the same node.
    fn settle(&mut self, sequence: &str) -> Result<(), MethodError> {
        let Some(newest) = self.back.len().checked_sub(1) else {
            return Ok(());
        };
        let mut alive: Vec<u32> = (0..self.back[newest].len() as u32).collect();
        let mut level = newest;
        loop {
            if let [only] = alive[..] {
                return self.hand_out(level, only, sequence);
            }
            if level == 0 {
                return Ok(());
            }
            for i in &mut alive {
                *i = self.back[level]
                    .get(*i as usize)
                    .ok_or_else(|| broken(sequence))?
                    .1;
            }
            alive.sort_unstable();
            alive.dedup();
            level -= 1;
        }
    }

    /// Fixed-lag decision when the paths have not met for [`MAX_UNSETTLED`] frames: the best
    /// path's older half is handed out and the paths that do not pass through it are dropped.
    fn commit_best(&mut self, sequence: &str) -> Result<(), MethodError> {
        let newest = self.back.len() - 1;
        let level = self.max_unsettled / 2 - 1;
        self.commits += 1;
        let mut ancestor: Vec<u32> = (0..self.back[newest].len() as u32).collect();
        for l in (level + 1..=newest).rev() {
            for i in &mut ancestor {
                *i = self.back[l]
                    .get(*i as usize)
                    .ok_or_else(|| broken(sequence))?
                    .1;
            }
        }
        let Some(&best) = ancestor.first() else {
            return Err(broken(sequence));
        };
        let keep: Vec<bool> = ancestor.iter().map(|&a| a == best).collect();
        let mut k = keep.iter();
        self.cur.retain(|_| k.next().copied().unwrap_or(false));
        let mut k = keep.iter();
        self.back[newest].retain(|_| k.next().copied().unwrap_or(false));
        self.hand_out(level, best, sequence)
    }

    /// Hands out levels `0..=level` along the path through entry `idx` of `level`.
    fn hand_out(&mut self, level: usize, mut idx: u32, sequence: &str) -> Result<(), MethodError> {
        let start = self.settled.len();
        self.settled.resize(start + level + 1, 0);
        for l in (0..=level).rev() {
            let &(node, from) = self.back[l]
                .get(idx as usize)
                .ok_or_else(|| broken(sequence))?;
            self.settled[start + l] = node;
            idx = from;
        }
        self.back.drain(..=level);
        Ok(())
    }

    fn take_settled(&mut self) -> Vec<u32> {
        std::mem::take(&mut self.settled)
    }

    /// After the last frame: the rest, along the best path.
    fn finish(&mut self, sequence: &str) -> Result<Vec<u32>, MethodError> {
        if let Some(newest) = self.back.len().checked_sub(1) {
            self.hand_out(newest, 0, sequence)?;
        }
        Ok(self.take_settled())
    }
}

fn broken(sequence: &str) -> MethodError {
    MethodError::sequence(sequence, "internal error: broken Viterbi back-pointer")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motiongraph::{train, GraphConfig};
    use crate::synth::sequence;
    use you2me_core::Capture;

    fn part(quant: Quantisation, scene: bool) -> GraphPart {
        let train_seqs: Vec<SequenceData> = (0..4)
            .map(|i| {
                sequence(
                    Capture::Kinect,
                    &format!("t{i}"),
                    700,
                    [0.5, 0.3, 0.2],
                    scene,
                    500 + i,
                )
                .seq
            })
            .collect();
        let refs: Vec<&SequenceData> = train_seqs.iter().collect();
        let cfg = GraphConfig {
            k: 60,
            k_upper: 80,
            k_lower: 20,
            ..GraphConfig::default()
        };
        train(quant, Capture::Kinect, &refs, &cfg, 3).unwrap().0
    }

    /// Decodes `seq` in blocks of `size` frames; returns the nodes, the most frames that were
    /// received but not answered at once, and the decoder's statistics.
    fn in_blocks(
        g: &GraphPart,
        seq: &SequenceData,
        size: usize,
        max_unsettled: usize,
    ) -> (Vec<u32>, usize, usize, usize) {
        let mut d = GraphDecoder::with_max_unsettled(g, max_unsettled);
        let mut out = Vec::new();
        let mut behind = 0;
        let mut start = 0;
        while start < seq.frames() {
            let end = (start + size).min(seq.frames());
            out.extend(d.push(&seq.frames_range(start, end)).unwrap());
            assert!(out.len() <= end, "answered frames not received yet");
            behind = behind.max(end - out.len());
            start = end;
        }
        out.extend(d.finish().unwrap());
        (out, behind, d.viterbi.longest, d.viterbi.commits)
    }

    #[test]
    fn blocks_of_any_size_decode_as_the_whole_sequence_and_answer_soon() {
        for quant in [Quantisation::Full, Quantisation::Split] {
            for scene in [false, true] {
                let g = part(quant, scene);
                let test = sequence(Capture::Kinect, "long", 3000, [0.4, 0.4, 0.2], scene, 77).seq;
                let whole = g.decode(&test).unwrap();
                assert_eq!(whole.len(), 3000);
                for size in [1, 31, 1024] {
                    let (got, behind, longest, commits) = in_blocks(&g, &test, size, MAX_UNSETTLED);
                    assert!(
                        got == whole,
                        "{quant:?} scene {scene}, blocks of {size}: nodes differ"
                    );
                    assert_eq!(commits, 0);
                    eprintln!("{quant:?} scene {scene} blocks {size}: at most {behind} frames behind, {longest} unsettled");
                    // the look-ahead of the features (window + sit window) plus the beam's
                    // unsettled stretch, plus one block
                    assert!(behind <= 400 + size, "{behind} frames behind");
                }
            }
        }
    }

    #[test]
    fn paths_that_do_not_meet_are_cut_at_the_lag_the_same_way_for_any_blocks() {
        let g = part(Quantisation::Full, false);
        let test = sequence(Capture::Kinect, "long", 1500, [0.4, 0.4, 0.2], false, 78).seq;
        let (whole, _, longest, commits) = in_blocks(&g, &test, 1500, 4);
        assert_eq!(whole.len(), 1500);
        assert!(commits > 0, "the lag of 4 frames never forced a decision");
        assert!(longest <= 4, "{longest} frames unsettled");
        for size in [1, 7, 100] {
            let (got, _, _, c) = in_blocks(&g, &test, size, 4);
            assert!(got == whole, "blocks of {size}: nodes differ");
            assert_eq!(c, commits);
        }
        // A path cut every few frames is another path (of valid nodes) than the exact one.
        let exact = g.decode(&test).unwrap();
        assert!(whole.iter().all(|&n| (n as usize) < g.n));
        let same = whole.iter().zip(&exact).filter(|(a, b)| a == b).count();
        eprintln!("lag 4: {commits} decisions, {same} of 1500 frames as the exact decode");
        assert!(
            same < 1500,
            "cutting made no difference; the test exercises nothing"
        );
    }

    #[test]
    fn window_sums_match_prefix_differences() {
        let rows: Vec<[f64; 2]> = (0..20).map(|i| [i as f64 * 0.1, (i * i) as f64]).collect();
        let mut w = WindowSums::new(2, 3);
        let mut got = Vec::new();
        let mut out = [0.0; 2];
        for r in &rows {
            w.push(r);
            while let Some((i, n)) = w.take(false, &mut out) {
                got.push((i, n, out));
            }
        }
        while let Some((i, n)) = w.take(true, &mut out) {
            got.push((i, n, out));
        }
        assert_eq!(got.len(), 20);
        for (k, (i, n, s)) in got.iter().enumerate() {
            assert_eq!(*i, k);
            let (a, b) = window_bounds(k, 20, 3);
            assert_eq!(*n, b - a);
            let want: f64 = rows[a..b].iter().map(|r| r[1]).sum();
            assert!((s[1] - want).abs() < 1e-9, "frame {k}: {} vs {want}", s[1]);
        }
        assert!(w.pre.len() <= 2 * (2 * 3 + 2));
    }
}
