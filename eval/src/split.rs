//! Train/test splits.
//!
//! No official split was ever published (dataset-formats §7). The built-in default is the
//! split of the public derivative AG-EgoPose, which matches the paper's Panoptic 7/7 and
//! Kinect test count (17 train / 10 test, against the paper's 18 / 10), and is labelled
//! unofficial everywhere. Users can supply their own split as TOML.

use crate::EvalError;
use serde::Deserialize;
use std::collections::BTreeSet;
use std::path::Path;
use you2me_core::sequence::validate_sequence_name;
use you2me_core::Capture;

/// The split used when none is named.
pub const DEFAULT_SPLIT: &str = "unofficial-age";

/// Names accepted by [`builtin_split`].
pub const BUILTIN_SPLITS: [&str; 2] = [DEFAULT_SPLIT, "all"];

/// A train/test split of sequence names.
///
/// Entries are plain release names (`convo43`, `11-hand2`: unique across captures) or, in
/// user files, qualified as `capture/name` (`kinect/convo43`, `cmu/1-catch1`) when names
/// collide. Use [`Split::in_test`] / [`Split::in_train`] rather than searching the lists:
/// they understand both forms and the `all` split, whose lists are empty.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    pub name: String,
    pub train: Vec<String>,
    pub test: Vec<String>,
    pub official: bool,
    /// Every sequence is in both train and test (the `all` split).
    pub everything: bool,
}

fn matches(entry: &str, capture: Capture, sequence: &str) -> bool {
    match entry.split_once('/') {
        Some((c, name)) => Capture::parse(c) == Some(capture) && name == sequence,
        None => entry == sequence,
    }
}

impl Split {
    pub fn in_test(&self, capture: Capture, sequence: &str) -> bool {
        self.everything || self.test.iter().any(|e| matches(e, capture, sequence))
    }
    pub fn in_train(&self, capture: Capture, sequence: &str) -> bool {
        self.everything || self.train.iter().any(|e| matches(e, capture, sequence))
    }
    /// How reports should name the split, with its status.
    pub fn label(&self) -> String {
        if self.everything {
            format!(
                "{} (train = test = every sequence; not a held-out evaluation)",
                self.name
            )
        } else if self.official {
            format!("{} (official)", self.name)
        } else {
            format!("{} (unofficial)", self.name)
        }
    }
}

const AGE_TRAIN: [&str; 24] = [
    // Panoptic (7)
    "1-catch1",
    "2-catch2",
    "4-convo1",
    "5-convo2",
    "6-convo3",
    "10-hand1",
    "13-sports1",
    // Kinect (17)
    "patty1",
    "patty2",
    "patty5",
    "patty26",
    "patty27",
    "patty28",
    "patty30",
    "catch36",
    "catch37",
    "catch39",
    "catch40",
    "convo43",
    "convo46",
    "convo47",
    "convo53",
    "sport56",
    "sport58",
];

const AGE_TEST: [&str; 17] = [
    // Panoptic (7)
    "3-catch3",
    "7-convo4",
    "8-convo5",
    "9-convo6",
    "11-hand2",
    "12-hand3",
    "14-sports2",
    // Kinect (10)
    "patty31",
    "patty32",
    "patty34",
    "patty35",
    "catch41",
    "catch42",
    "catch55",
    "convo54",
    "convo59",
    "sport57",
];

/// A split shipped with the tool: `unofficial-age` (the default) or `all`.
pub fn builtin_split(name: &str) -> Option<Split> {
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
    match name {
        DEFAULT_SPLIT => Some(Split {
            name: name.to_string(),
            train: owned(&AGE_TRAIN),
            test: owned(&AGE_TEST),
            official: false,
            everything: false,
        }),
        "all" => Some(Split {
            name: name.to_string(),
            train: vec![],
            test: vec![],
            official: false,
            everything: true,
        }),
        _ => None,
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SplitFile {
    name: String,
    #[serde(default)]
    train: Vec<String>,
    test: Vec<String>,
    #[serde(default)]
    official: bool,
}

/// Read a split from TOML: `name = "..."`, `train = [...]`, `test = [...]`, optionally
/// `official = true`. Names must be valid sequence names, appear once, and not be in both
/// lists (that would score on training data; the `all` split exists for that).
pub fn load_split(path: &Path) -> Result<Split, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    let bad = |message: String| EvalError::Split {
        path: path.to_path_buf(),
        message,
    };
    let file: SplitFile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
    if file.name.trim().is_empty() {
        return Err(bad("`name` is empty".into()));
    }
    if file.test.is_empty() {
        return Err(bad("`test` lists no sequence".into()));
    }
    let canonical = |entry: &str| -> Result<String, EvalError> {
        let (capture, name) = match entry.split_once('/') {
            Some((c, n)) => (
                Some(Capture::parse(c).ok_or_else(|| {
                    bad(format!(
                        "{entry:?}: unknown capture {c:?} (kinect, panoptic or cmu)"
                    ))
                })?),
                n,
            ),
            None => (None, entry),
        };
        validate_sequence_name(name).map_err(|e| bad(e.to_string()))?;
        Ok(match capture {
            Some(c) => format!("{}/{name}", c.name()),
            None => name.to_string(),
        })
    };
    let mut lists = [Vec::new(), Vec::new()];
    for (which, list) in [(0, &file.train), (1, &file.test)] {
        let mut seen = BTreeSet::new();
        for entry in list {
            let c = canonical(entry)?;
            if !seen.insert(c.clone()) {
                return Err(bad(format!(
                    "{entry:?} is listed twice in `{}`",
                    ["train", "test"][which]
                )));
            }
            lists[which].push(c);
        }
    }
    let [train, test] = lists;
    // A plain name overlaps any qualified entry with that name.
    let base = |e: &str| e.rsplit('/').next().unwrap_or(e).to_string();
    for t in &test {
        for r in &train {
            let overlap = if t.contains('/') && r.contains('/') {
                t == r
            } else {
                base(t) == base(r)
            };
            if overlap {
                return Err(bad(format!("{t:?} is in both `train` and `test`")));
            }
        }
    }
    Ok(Split {
        name: file.name,
        train,
        test,
        official: file.official,
        everything: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_unofficial_split_has_documented_counts() {
        let s = builtin_split(DEFAULT_SPLIT).unwrap();
        assert!(!s.official && !s.everything);
        let count = |v: &[String], pano: bool| v.iter().filter(|n| n.contains('-') == pano).count();
        assert_eq!((count(&s.train, true), count(&s.test, true)), (7, 7));
        assert_eq!((count(&s.train, false), count(&s.test, false)), (17, 10));
        for n in s.train.iter().chain(&s.test) {
            assert!(
                you2me_core::Activity::from_sequence_name(n).is_some(),
                "{n}"
            );
        }
        assert!(s.in_test(Capture::Kinect, "patty31") && !s.in_train(Capture::Kinect, "patty31"));
        assert!(s.label().contains("unofficial"));
        let all = builtin_split("all").unwrap();
        assert!(all.in_test(Capture::Panoptic, "anything") && all.in_train(Capture::Kinect, "x"));
        assert!(builtin_split("nope").is_none());
    }

    #[test]
    fn toml_splits_load_and_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, "name = \"mine\"\ntrain = [\"convo43\", \"cmu/1-catch1\"]\ntest = [\"kinect/patty31\"]\n").unwrap();
        let s = load_split(&p).unwrap();
        assert_eq!(s.train, vec!["convo43", "panoptic/1-catch1"]);
        assert!(s.in_test(Capture::Kinect, "patty31"));
        assert!(!s.in_test(Capture::Panoptic, "patty31"));
        assert!(s.in_train(Capture::Panoptic, "1-catch1"));
        for (text, why) in [
            ("name = \"x\"\ntrain = [\"a1\"]\ntest = [\"a1\"]\n", "both"),
            ("name = \"x\"\ntest = [\"a1\", \"a1\"]\n", "twice"),
            ("name = \"x\"\ntest = [\"../etc\"]\n", "unknown capture"),
            ("name = \"x\"\ntest = [\"kinect/../etc\"]\n", "dot"),
            ("name = \"x\"\ntest = [\"kinect/a b\"]\n", "allowed"),
            ("name = \"x\"\ntest = [\"mars/a1\"]\n", "unknown capture"),
            ("name = \"x\"\ntest = []\n", "no sequence"),
            ("name = \"x\"\ntest = [\"a\"]\ntset = []\n", "unknown field"),
            ("name = \"x\"\ntest = [\"a\"\n", ""),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = load_split(&p).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(why), "{text:?} -> {e}");
        }
    }
}
