//! "Did you mean …?": the closest candidate by edit distance.

/// The candidate closest to `word` by Levenshtein distance, if it is close
/// enough to be a plausible typo: at most a third of the word's length, and
/// at least one edit allowed. Words shorter than three characters get no
/// suggestion (every short word is one edit from another).
///
/// ```
/// use sigmatask::suggest::closest;
/// assert_eq!(closest("sigma-widht", &["particles", "sigma-width", "force"]), Some("sigma-width"));
/// assert_eq!(closest("xyz", &["particles", "force"]), None);
/// assert_eq!(closest("q", &["x", "y"]), None);
/// ```
pub fn closest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let length = word.chars().count();
    if length < 3 {
        return None;
    }
    let limit = (length / 3).max(1);
    candidates
        .iter()
        .map(|c| (levenshtein(word, c), *c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

/// The Levenshtein edit distance between two strings, in characters.
///
/// ```
/// assert_eq!(sigmatask::suggest::levenshtein("grasp", "grasps"), 1);
/// assert_eq!(sigmatask::suggest::levenshtein("", "abc"), 3);
/// ```
pub fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != *cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}
