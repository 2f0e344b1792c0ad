//! Captures, activities and sequence names.

use crate::error::{CoreError, Result};
use crate::skeleton::JointSet;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A capture system of the release. The Panoptic release folder is called `cmu`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Capture {
    Kinect,
    Panoptic,
}

impl Capture {
    pub const ALL: [Capture; 2] = [Capture::Kinect, Capture::Panoptic];
    pub fn name(self) -> &'static str {
        match self {
            Capture::Kinect => "kinect",
            Capture::Panoptic => "panoptic",
        }
    }
    /// Folder name in the public release.
    pub fn release_dir(self) -> &'static str {
        match self {
            Capture::Kinect => "kinect",
            Capture::Panoptic => "cmu",
        }
    }
    pub fn joint_set(self) -> JointSet {
        match self {
            Capture::Kinect => JointSet::Kinect25,
            Capture::Panoptic => JointSet::Panoptic19,
        }
    }
    /// Sign of the vertical axis (y) that points up in the released ground truth:
    /// Kinect camera space has +y up, the Panoptic world frame has +y down.
    pub fn up_sign(self) -> f64 {
        match self {
            Capture::Kinect => 1.0,
            Capture::Panoptic => -1.0,
        }
    }
    pub fn parse(s: &str) -> Option<Capture> {
        match s {
            "kinect" => Some(Capture::Kinect),
            "panoptic" | "cmu" => Some(Capture::Panoptic),
            _ => None,
        }
    }
}

impl fmt::Display for Capture {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activity {
    Conversation,
    HandGames,
    ThrowCatch,
    Sports,
}

impl Activity {
    pub const ALL: [Activity; 4] = [
        Activity::Conversation,
        Activity::HandGames,
        Activity::ThrowCatch,
        Activity::Sports,
    ];
    pub fn key(self) -> &'static str {
        match self {
            Activity::Conversation => "conversation",
            Activity::HandGames => "hand_games",
            Activity::ThrowCatch => "throw_catch",
            Activity::Sports => "sports",
        }
    }
    pub fn parse(s: &str) -> Option<Activity> {
        Activity::ALL.into_iter().find(|a| a.key() == s)
    }
    /// The activity of a release sequence, from its name token (INTERFACE.md):
    /// `convo` -> conversation, `patty`/`hand` -> hand games, `catch` -> throw-catch,
    /// `sport`/`sports` -> sports. `1-catch1` and `catch41` both work.
    pub fn from_sequence_name(name: &str) -> Option<Activity> {
        let stem = name.split_once('-').map(|(_, rest)| rest).unwrap_or(name);
        let token: String = stem
            .chars()
            .take_while(|c| c.is_ascii_alphabetic())
            .collect();
        match token.to_ascii_lowercase().as_str() {
            "convo" => Some(Activity::Conversation),
            "patty" | "hand" => Some(Activity::HandGames),
            "catch" => Some(Activity::ThrowCatch),
            "sport" | "sports" => Some(Activity::Sports),
            _ => None,
        }
    }
}

impl fmt::Display for Activity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// Check that a sequence name is a plain name that can never escape a directory:
/// ASCII letters, digits, `-`, `_`, `.` (not leading), at most 128 characters.
pub fn validate_sequence_name(name: &str) -> Result<()> {
    let bad = |why| {
        Err(CoreError::SequenceName {
            name: name.to_string(),
            why,
        })
    };
    if name.is_empty() {
        return bad("empty");
    }
    if name.len() > 128 {
        return bad("longer than 128 characters");
    }
    if name.starts_with('.') {
        return bad("starts with a dot");
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.')
    {
        return bad("only ASCII letters, digits, '-', '_' and '.' are allowed");
    }
    Ok(())
}

/// The name a release folder is ingested under. A plain name (see
/// [`validate_sequence_name`]) is kept as it is. A name with other printable characters
/// (spaces, non-ASCII letters, brackets: `convo43 (copie é)`) is a valid sequence whose output
/// name replaces each run of such characters with `_`, trims `_` at the ends, keeps at most
/// 100 characters and appends `_` and the first 8 hex digits of the sha256 of the folder name,
/// so two folders never share an output name (`convo43_copie_<8 hex>`; the activity token is
/// kept, and `_` is not the `-` the activity parser splits on). A name that cannot be a file
/// name here is an error: empty, a leading dot (`.hidden`, `..\..\convo43`), a path
/// separator, a control character, or longer than 128 characters.
pub fn output_sequence_name(folder: &str) -> Result<std::borrow::Cow<'_, str>> {
    let bad = |why| {
        Err(CoreError::SequenceName {
            name: folder.to_string(),
            why,
        })
    };
    if folder.is_empty() {
        return bad("empty");
    }
    if folder.chars().count() > 128 {
        return bad("longer than 128 characters");
    }
    if folder.starts_with('.') {
        return bad("starts with a dot");
    }
    if folder.contains(['/', '\\']) {
        return bad("contains a path separator");
    }
    if folder.chars().any(char::is_control) {
        return bad("contains a control character");
    }
    if validate_sequence_name(folder).is_ok() {
        return Ok(std::borrow::Cow::Borrowed(folder));
    }
    let plain = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.';
    let mut stem = String::with_capacity(folder.len());
    for c in folder.chars() {
        if plain(c) {
            stem.push(c);
        } else if !stem.ends_with('_') {
            stem.push('_');
        }
    }
    let stem: String = stem.trim_matches('_').chars().take(100).collect();
    use sha2::Digest;
    let digest = sha2::Sha256::digest(folder.as_bytes());
    let hash: String = digest.iter().take(4).map(|b| format!("{b:02x}")).collect();
    let name = if stem.is_empty() || stem.starts_with('.') {
        format!("seq_{hash}")
    } else {
        format!("{stem}_{hash}")
    };
    validate_sequence_name(&name)?;
    Ok(std::borrow::Cow::Owned(name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn activities_from_release_names() {
        let cases = [
            ("convo43", Activity::Conversation),
            ("patty31", Activity::HandGames),
            ("catch41", Activity::ThrowCatch),
            ("sport57", Activity::Sports),
            ("1-catch1", Activity::ThrowCatch),
            ("5-convo2", Activity::Conversation),
            ("10-hand1", Activity::HandGames),
            ("14-sports2", Activity::Sports),
        ];
        for (name, act) in cases {
            assert_eq!(Activity::from_sequence_name(name), Some(act), "{name}");
        }
        assert_eq!(Activity::from_sequence_name("walk3"), None);
    }

    #[test]
    fn names_cannot_escape() {
        assert!(validate_sequence_name("convo43").is_ok());
        assert!(validate_sequence_name("14-sports2").is_ok());
        for bad in ["", "..", "../x", "a/b", ".hidden", "a b", "x\u{0}"] {
            assert!(validate_sequence_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn folder_names_map_to_safe_output_names() {
        assert_eq!(output_sequence_name("convo43").unwrap(), "convo43");
        assert_eq!(output_sequence_name("2-catch2").unwrap(), "2-catch2");
        let copy = output_sequence_name("convo43 (copie é)").unwrap();
        assert!(
            copy.starts_with("convo43_copie_") && copy.len() == "convo43_copie_".len() + 8,
            "{copy}"
        );
        assert!(validate_sequence_name(&copy).is_ok());
        assert_eq!(
            Activity::from_sequence_name(&copy),
            Some(Activity::Conversation)
        );
        assert_eq!(
            output_sequence_name("3-catch3 bis")
                .unwrap()
                .split_once('-')
                .unwrap()
                .0,
            "3"
        );
        assert_eq!(
            Activity::from_sequence_name(&output_sequence_name("3-catch3 bis").unwrap()),
            Some(Activity::ThrowCatch)
        );
        // distinct folders, distinct names; the same folder, the same name
        assert_ne!(
            output_sequence_name("convo43 (1)").unwrap(),
            output_sequence_name("convo43 (2)").unwrap()
        );
        assert_eq!(
            output_sequence_name("convo43 é").unwrap(),
            output_sequence_name("convo43 é").unwrap()
        );
        assert!(output_sequence_name("é").unwrap().starts_with("seq_"));
        for bad in [
            "",
            ".hidden",
            "..\\..\\convo43",
            "../convo43",
            "a/b",
            "convo\u{1}43",
            "convo43\n",
            &"x".repeat(129),
        ] {
            assert!(output_sequence_name(bad).is_err(), "{bad:?}");
        }
    }
}
