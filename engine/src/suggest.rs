//! "did you mean …?": the known name nearest a misspelt one.

/// The number of single-character insertions, deletions and substitutions that turn
/// `a` into `b` (Levenshtein distance, by characters).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

/// The candidate nearest `name`, when it is near enough to be a typo of it: at most
/// one edit in four characters (at least one), and nearer than every other candidate.
pub fn nearest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (name.chars().count() / 4).max(1);
    let mut best: Option<(usize, &str)> = None;
    let mut tied = false;
    for c in candidates {
        let d = edit_distance(name, c);
        if d == 0 || d > limit {
            continue;
        }
        match best {
            Some((bd, _)) if d > bd => {}
            Some((bd, _)) if d == bd => tied = true,
            _ => {
                best = Some((d, c));
                tied = false;
            }
        }
    }
    best.filter(|_| !tied).map(|(_, c)| c)
}

/// `"; did you mean `x`?"` for the nearest candidate, else empty.
pub fn did_you_mean<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    nearest(name, candidates).map_or(String::new(), |c| format!("; did you mean `{c}`?"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_count_insertions_deletions_and_substitutions() {
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("branchs", "branches"), 1);
        assert_eq!(edit_distance("ego_sped", "ego_speed"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn only_a_near_and_unambiguous_name_is_suggested() {
        let names = ["branches", "seed", "scenario", "ego_speed", "ego_accel"];
        assert_eq!(nearest("branchs", names), Some("branches"));
        assert_eq!(nearest("ego_sped", names), Some("ego_speed"));
        assert_eq!(nearest("colour", names), None, "nothing near");
        assert_eq!(nearest("seed", names), None, "an exact name is no typo");
        assert_eq!(
            nearest("sed", ["seed", "send"]),
            None,
            "a tie suggests nothing"
        );
        assert_eq!(did_you_mean("branchs", names), "; did you mean `branches`?");
    }
}
