//! The methods the toolkit knows, by name. This is the one place a method's name is spelled:
//! the CLI parses it here, model folders and `metrics.json` record [`MethodId::name`], and each
//! method's crate matches on the variants it implements.

use std::fmt;

/// Which family a method belongs to: which crate trains and runs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Family {
    /// Stand, Sit and MotionGraph (`you2me-baselines`).
    Baseline,
    /// DeconvNet on the ego frames (`you2me-deconvnet`).
    DeconvNet,
    /// The You2Me model and its ablations (`you2me-model`).
    You2Me,
    /// Predictions made by an outside implementation, read from files.
    External,
}

/// A method of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MethodId {
    Stand,
    Sit,
    MotionGraph,
    /// MotionGraph over the split (upper / lower) quantisation.
    MotionGraph2,
    DeconvNet,
    Ours,
    OursNoOt,
    OursNoXt,
    OursNoBoth,
    OursSingle,
    OursRegression,
    External,
}

impl MethodId {
    /// Every method, in the order the CLI lists them.
    pub const ALL: [MethodId; 12] = [
        MethodId::Stand,
        MethodId::Sit,
        MethodId::MotionGraph,
        MethodId::MotionGraph2,
        MethodId::DeconvNet,
        MethodId::Ours,
        MethodId::OursNoOt,
        MethodId::OursNoXt,
        MethodId::OursNoBoth,
        MethodId::OursSingle,
        MethodId::OursRegression,
        MethodId::External,
    ];

    /// The name users type and artifacts record.
    pub const fn name(self) -> &'static str {
        match self {
            MethodId::Stand => "stand",
            MethodId::Sit => "sit",
            MethodId::MotionGraph => "motiongraph",
            MethodId::MotionGraph2 => "motiongraph2",
            MethodId::DeconvNet => "deconvnet",
            MethodId::Ours => "ours",
            MethodId::OursNoOt => "ours-no-ot",
            MethodId::OursNoXt => "ours-no-xt",
            MethodId::OursNoBoth => "ours-no-both",
            MethodId::OursSingle => "ours-single",
            MethodId::OursRegression => "ours-regression",
            MethodId::External => "external",
        }
    }

    pub fn parse(name: &str) -> Option<MethodId> {
        MethodId::ALL.into_iter().find(|m| m.name() == name)
    }

    pub const fn family(self) -> Family {
        match self {
            MethodId::Stand | MethodId::Sit | MethodId::MotionGraph | MethodId::MotionGraph2 => {
                Family::Baseline
            }
            MethodId::DeconvNet => Family::DeconvNet,
            MethodId::Ours
            | MethodId::OursNoOt
            | MethodId::OursNoXt
            | MethodId::OursNoBoth
            | MethodId::OursSingle
            | MethodId::OursRegression => Family::You2Me,
            MethodId::External => Family::External,
        }
    }

    /// The methods of one family, in [`MethodId::ALL`]'s order.
    pub fn of_family(family: Family) -> Vec<MethodId> {
        MethodId::ALL
            .into_iter()
            .filter(|m| m.family() == family)
            .collect()
    }

    /// The methods that are trained (every one but `external`), in [`MethodId::ALL`]'s order.
    pub fn trained() -> Vec<MethodId> {
        MethodId::ALL
            .into_iter()
            .filter(|m| m.family() != Family::External)
            .collect()
    }

    /// The names of `methods`, joined by ", " (for messages).
    pub fn list(methods: &[MethodId]) -> String {
        methods
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl fmt::Display for MethodId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_are_unique() {
        for m in MethodId::ALL {
            assert_eq!(MethodId::parse(m.name()), Some(m));
        }
        let mut names: Vec<&str> = MethodId::ALL.iter().map(|m| m.name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), MethodId::ALL.len());
        assert_eq!(MethodId::parse("Ours"), None);
        assert_eq!(MethodId::trained().len(), 11);
        assert_eq!(MethodId::of_family(Family::You2Me).len(), 6);
    }
}
