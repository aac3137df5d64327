//! Where every seed and call key of a run comes from: the master seed mixed with the
//! stage, the branch and what the seed is for (its [`CallItem`]), so a run is the same
//! for a seed and a resumed stage draws what the uninterrupted one drew.

/// The branch slot of [`derive_seed`] that target-test seeds use: no branch has it, so
/// the target test's episodes depend on the stage only.
pub const TARGET_TEST_STREAM: u32 = u32::MAX;

/// What a seed of a stage and branch is for. Its [`number`](CallItem::number) is the
/// `item` of [`derive_seed`] and of an agent call's key (the memory's
/// `agent_calls.item`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CallItem {
    /// The orchestrator's plan (branch 0).
    Plan,
    /// The reward analyst (branch 0).
    RewardAnalysis,
    /// The curriculum analyst (branch 0).
    CurriculumAnalysis,
    /// A branch's reward generator.
    Reward,
    /// A branch's curriculum generator.
    Curriculum,
    /// The curriculum analyst of the `seq`-th curriculum regenerated within the stage
    /// (`seq` from 1).
    RegeneratedAnalysis(u32),
    /// The curriculum generator of the `seq`-th regenerated curriculum.
    RegeneratedCurriculum(u32),
    /// A branch's own seed: its policy's sampling RNG and its environments' streams.
    Branch,
    /// The scorer of a branch's `k`-th clip.
    Score(u32),
    /// The reflection agent (branch 0).
    Reflection,
    /// A branch's `i`-th in-training test episode.
    TestEpisode(u32),
    /// The `i`-th target-test episode (on the [`TARGET_TEST_STREAM`] branch slot).
    TargetTestEpisode(u32),
}

impl CallItem {
    /// The item number (the values runs have always used, so old runs read the same).
    pub fn number(self) -> u32 {
        match self {
            CallItem::Plan => 0,
            CallItem::RewardAnalysis => 1,
            CallItem::CurriculumAnalysis => 2,
            CallItem::Reward => 3,
            CallItem::Curriculum => 4,
            CallItem::RegeneratedAnalysis(seq) => 10 * seq + 5,
            CallItem::RegeneratedCurriculum(seq) => 10 * seq + 6,
            CallItem::Branch => 100,
            CallItem::Score(k) => 200 + k,
            CallItem::Reflection => 300,
            CallItem::TestEpisode(i) => 1000 + i,
            CallItem::TargetTestEpisode(i) => i,
        }
    }
}

/// A seed for (stage, branch, item) derived from the master seed.
pub fn derive_seed(seed: u64, stage: u32, branch: u32, item: CallItem) -> u64 {
    let mut z = seed
        ^ (u64::from(stage) << 40)
        ^ (u64::from(branch) << 20)
        ^ u64::from(item.number())
        ^ 0x0C5A_11D0_0000_0000;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn call_items_keep_their_numbers_and_stay_apart() {
        let items = [
            (CallItem::Plan, 0),
            (CallItem::RewardAnalysis, 1),
            (CallItem::CurriculumAnalysis, 2),
            (CallItem::Reward, 3),
            (CallItem::Curriculum, 4),
            (CallItem::RegeneratedAnalysis(1), 15),
            (CallItem::RegeneratedCurriculum(9), 96),
            (CallItem::Branch, 100),
            (CallItem::Score(2), 202),
            (CallItem::Reflection, 300),
            (CallItem::TestEpisode(7), 1007),
        ];
        for (item, n) in items {
            assert_eq!(item.number(), n, "{item:?}");
        }
        let mut numbers: Vec<u32> = items.iter().map(|(i, _)| i.number()).collect();
        numbers.sort_unstable();
        numbers.dedup();
        assert_eq!(numbers.len(), items.len());
        assert_ne!(
            derive_seed(7, 1, 0, CallItem::Reward),
            derive_seed(7, 1, 1, CallItem::Reward)
        );
    }

    #[test]
    fn call_seeds_stay_distinct_on_the_wire() {
        // A server gets `Sampling::wire_seed` (within 0..2^31−1): the calls of a run
        // still get seeds of their own.
        let mut seen = std::collections::HashSet::new();
        for master in [0, 7, u64::MAX] {
            for stage in 1..=5 {
                for branch in 0..5 {
                    for item in [CallItem::Plan, CallItem::Reward, CallItem::Score(2)] {
                        let sampling = ogr_agents::Sampling {
                            seed: derive_seed(master, stage, branch, item),
                            ..Default::default()
                        };
                        let wire = sampling.wire_seed();
                        assert!(wire <= ogr_agents::vlm::MAX_WIRE_SEED, "{wire}");
                        seen.insert(wire);
                    }
                }
            }
        }
        assert_eq!(seen.len(), 3 * 5 * 5 * 3, "no two calls share a seed");
    }
}
