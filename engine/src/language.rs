//! Instruction grounding (DESIGN §6, ../shared/notes/language.md).
//!
//! Grounding is deterministic: the instruction is normalised (case,
//! whitespace, punctuation), its template words are removed, and the one word
//! left — the slot — is mapped through an alias table to a hook label. A slot
//! that is not in the table ("red"), or that names a hook the rack does not
//! have, is rejected with the list of valid instructions for that rack. Sentence
//! embeddings are *not* used to decide: measured with MiniLM, "red rack" is as
//! close to the vocabulary as some correct paraphrases.
//!
//! The network is conditioned on a frozen sentence embedding per label, from
//! the shipped table `assets/weights/lhgd/language.json` (all-MiniLM-L6-v2; how it was
//! made is recorded in the file and in `tools/embed_instructions.py`).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The label meaning "any hook of the rack".
pub const ARBITRARY: &str = "arbitrary";

/// Words of the instruction template that carry no choice.
const TEMPLATE: &[&str] = &[
    "place", "put", "hang", "set", "move", "the", "a", "my", "this", "mug", "cup", "on", "onto", "to",
    "rack", "hook", "one", "please", "peg",
];

/// Paraphrases → label. Labels map to themselves.
const ALIASES: &[(&str, &str)] = &[
    ("longer", "longer"),
    ("long", "longer"),
    ("longest", "longer"),
    ("shorter", "shorter"),
    ("short", "shorter"),
    ("shortest", "shorter"),
    ("higher", "higher"),
    ("high", "higher"),
    ("highest", "higher"),
    ("upper", "higher"),
    ("top", "higher"),
    ("lower", "lower"),
    ("low", "lower"),
    ("lowest", "lower"),
    ("bottom", "lower"),
    ("horizontal", "horizontal"),
    ("level", "horizontal"),
    ("tilted", "tilted"),
    ("slanted", "tilted"),
    ("inclined", "tilted"),
    ("angled", "tilted"),
    ("sloped", "tilted"),
    ("rectangular", "rectangular"),
    ("square", "rectangular"),
    ("cylindrical", "cylindrical"),
    ("round", "cylindrical"),
    ("circular", "cylindrical"),
    ("curved", "curved"),
    ("bent", "curved"),
    ("straight", "straight"),
    ("arbitrary", ARBITRARY),
    ("any", ARBITRARY),
    ("either", ARBITRARY),
    ("whichever", ARBITRARY),
];

/// An instruction the daemon cannot act on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LanguageError {
    #[error("cannot ground \"{instruction}\": {reason}{}; valid instructions for this rack: {}", suggestion.as_ref().map(|s| format!(" (did you mean \"{s}\"?)")).unwrap_or_default(), valid.join(" | "))]
    Ungrounded {
        instruction: String,
        reason: String,
        suggestion: Option<String>,
        valid: Vec<String>,
    },
    #[error("\"{instruction}\" names the {label} hook, which this rack does not have; valid instructions for this rack: {}", valid.join(" | "))]
    HookNotOnRack {
        instruction: String,
        label: String,
        valid: Vec<String>,
    },
    #[error("instruction embedding: {0}")]
    BadEmbedding(String),
}

/// What an instruction means for one rack.
#[derive(Debug, Clone, PartialEq)]
pub struct Grounded {
    /// The hook label, or `None` for "any hook".
    pub hook: Option<String>,
    /// The table label conditioning the network (`"arbitrary"` when `hook` is `None`).
    pub label: String,
}

/// The sentence of a label (the form the table was embedded from).
pub fn sentence(label: &str) -> String {
    format!("place the mug on the {label} rack")
}

fn valid_for(hooks: &[&str]) -> Vec<String> {
    hooks
        .iter()
        .chain(std::iter::once(&ARBITRARY))
        .map(|l| sentence(l))
        .collect()
}

/// Levenshtein distance (for "did you mean").
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, &cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + (ca != cb) as usize)
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// Lower-case, punctuation to spaces, words split on whitespace.
pub fn normalise(instruction: &str) -> Vec<String> {
    instruction
        .to_lowercase()
        .chars()
        .map(|c| if c.is_alphanumeric() || c == '-' { c } else { ' ' })
        .collect::<String>()
        .split_whitespace()
        .map(str::to_string)
        .collect()
}

/// Ground `instruction` against a rack whose hooks carry `hooks` labels.
pub fn ground(instruction: &str, hooks: &[&str]) -> Result<Grounded, LanguageError> {
    let words = normalise(instruction);
    let slots: Vec<&String> = words.iter().filter(|w| !TEMPLATE.contains(&w.as_str())).collect();
    let fail = |reason: String, suggestion: Option<String>| LanguageError::Ungrounded {
        instruction: instruction.to_string(),
        reason,
        suggestion,
        valid: valid_for(hooks),
    };
    let slot = match slots.as_slice() {
        [] => return Err(fail("it names no hook".into(), None)),
        [one] => one.as_str(),
        many => {
            let known: Vec<&str> = many
                .iter()
                .filter_map(|w| ALIASES.iter().find(|(a, _)| a == w).map(|(_, l)| *l))
                .collect();
            return Err(fail(
                format!(
                    "it has {} descriptive words ({}){}",
                    many.len(),
                    many.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
                    if known.len() > 1 { "; name one hook" } else { "" }
                ),
                None,
            ));
        }
    };
    let Some(&(_, label)) = ALIASES.iter().find(|(a, _)| *a == slot) else {
        let suggestion = ALIASES
            .iter()
            .map(|(a, l)| (edit_distance(slot, a), *l))
            .filter(|&(d, _)| d <= 2)
            .min_by_key(|&(d, _)| d)
            .map(|(_, l)| sentence(l));
        return Err(fail(format!("\"{slot}\" is not a hook attribute"), suggestion));
    };
    if label == ARBITRARY {
        return Ok(Grounded {
            hook: None,
            label: ARBITRARY.into(),
        });
    }
    if !hooks.contains(&label) {
        return Err(LanguageError::HookNotOnRack {
            instruction: instruction.to_string(),
            label: label.into(),
            valid: valid_for(hooks),
        });
    }
    Ok(Grounded {
        hook: Some(label.into()),
        label: label.into(),
    })
}

/// One entry of the embedding table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableEntry {
    pub label: String,
    pub sentence: String,
    pub embedding: Vec<f32>,
}

/// Why an instruction table could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error(
        "{}: {source} (the instruction table `language.json` is stored in the model's folder, beside config.json)",
        path.display()
    )]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not an instruction table: {message}", path.display())]
    Json {
        path: std::path::PathBuf,
        message: String,
    },
    #[error("{}: entry `{label}` has {found} values, the table's dim is {dim}", path.display())]
    Dimension {
        path: std::path::PathBuf,
        label: String,
        found: usize,
        dim: usize,
    },
}

/// A model's sentence-embedding table (`language.json` in its folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmbeddingTable {
    pub encoder: String,
    pub source: String,
    pub pooling: String,
    pub dim: usize,
    pub entries: Vec<TableEntry>,
}

/// A caller's own embedding must be at least this cosine-close to a table entry.
/// Table entries are up to 0.970 alike, so the midpoint of two of them is 0.9925
/// from both; only a re-encoding of the same sentence (≥ 0.9999, even from an f16
/// copy of the encoder) passes 0.999.
pub const EMBEDDING_MIN_COSINE: f32 = 0.999;

impl EmbeddingTable {
    pub fn load(path: &Path) -> Result<EmbeddingTable, TableError> {
        let text = std::fs::read_to_string(path).map_err(|source| TableError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let t: EmbeddingTable = serde_json::from_str(&text).map_err(|e| TableError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if let Some(bad) = t.entries.iter().find(|e| e.embedding.len() != t.dim) {
            return Err(TableError::Dimension {
                path: path.to_path_buf(),
                label: bad.label.clone(),
                found: bad.embedding.len(),
                dim: t.dim,
            });
        }
        Ok(t)
    }

    /// The embedding of a label.
    pub fn get(&self, label: &str) -> Option<&[f32]> {
        self.entries
            .iter()
            .find(|e| e.label == label)
            .map(|e| e.embedding.as_slice())
    }

    /// Ground a caller-supplied embedding: right dimension, finite, and within
    /// [`EMBEDDING_MIN_COSINE`] of a table entry whose hook the rack has.
    pub fn ground_embedding(&self, v: &[f32], hooks: &[&str]) -> Result<Grounded, LanguageError> {
        if v.len() != self.dim {
            return Err(LanguageError::BadEmbedding(format!(
                "{} values, the model was trained with {}-d {} embeddings",
                v.len(),
                self.dim,
                self.encoder
            )));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(LanguageError::BadEmbedding("non-finite value".into()));
        }
        // In f64: a caller's 1e38 entries must not overflow into a NaN
        // cosine, which `total_cmp` would rank above every real one.
        let norm = v.iter().map(|&x| f64::from(x) * f64::from(x)).sum::<f64>().sqrt();
        let (best, cos) = self
            .entries
            .iter()
            .map(|e| {
                let dot: f64 = e
                    .embedding
                    .iter()
                    .zip(v)
                    .map(|(&a, &b)| f64::from(a) * f64::from(b))
                    .sum();
                (e, (dot / norm.max(1e-12)) as f32)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| LanguageError::BadEmbedding("empty table".into()))?;
        // Written so that a NaN cosine is rejected too.
        if cos.is_nan() || cos < EMBEDDING_MIN_COSINE {
            return Err(LanguageError::BadEmbedding(format!(
                "nearest known instruction is \"{}\" at cosine {cos:.3} < {EMBEDDING_MIN_COSINE}: outside what the model has seen",
                best.sentence
            )));
        }
        ground(&best.sentence, hooks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEIGHT: [&str; 2] = ["higher", "lower"];

    #[test]
    fn the_vocabulary_and_its_paraphrases_ground() {
        assert_eq!(
            ground("place the mug on the higher rack", &HEIGHT)
                .unwrap()
                .hook
                .as_deref(),
            Some("higher")
        );
        for s in [
            "Place the mug on the UPPER rack.",
            "  put   the cup on the top hook ",
            "hang it low",
        ] {
            let g = ground(s, &HEIGHT);
            if s.contains("it") {
                // "it" is not a template word: two descriptive words → rejected.
                assert!(g.is_err(), "{s}");
            } else {
                assert_eq!(g.unwrap().hook.as_deref(), Some("higher"), "{s}");
            }
        }
        assert_eq!(
            ground("place the mug on the bottom rack", &HEIGHT).unwrap().label,
            "lower"
        );
        let any = ground("place the mug on the arbitrary rack", &HEIGHT).unwrap();
        assert_eq!((any.hook, any.label.as_str()), (None, ARBITRARY));
        assert_eq!(
            ground("place the mug on any rack", &["curved", "straight"])
                .unwrap()
                .hook,
            None
        );
    }

    #[test]
    fn the_red_rack_is_rejected_with_the_valid_list() {
        let err = ground("place the mug on the red rack", &HEIGHT).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, LanguageError::Ungrounded { .. }));
        assert!(msg.contains("\"red\" is not a hook attribute"), "{msg}");
        assert!(
            msg.contains("place the mug on the higher rack") && msg.contains("arbitrary"),
            "{msg}"
        );
    }

    #[test]
    fn misspellings_are_rejected_with_a_suggestion() {
        let err = ground("place the mug on the hihger rack", &HEIGHT)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("did you mean \"place the mug on the higher rack\""),
            "{err}"
        );
    }

    #[test]
    fn a_hook_of_another_rack_is_rejected() {
        let err = ground("place the mug on the tilted rack", &HEIGHT).unwrap_err();
        assert!(
            matches!(&err, LanguageError::HookNotOnRack { label, .. } if label == "tilted"),
            "{err}"
        );
        assert!(err.to_string().contains("place the mug on the lower rack"));
    }

    #[test]
    fn empty_and_ambiguous_instructions_are_rejected() {
        assert!(ground("", &HEIGHT).is_err());
        assert!(ground("place the mug on the rack", &HEIGHT).is_err());
        let err = ground("place the mug on the higher lower rack", &HEIGHT)
            .unwrap_err()
            .to_string();
        assert!(err.contains("name one hook"), "{err}");
    }

    #[test]
    fn the_shipped_table_grounds_its_own_vectors_and_rejects_others() {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets/weights/lhgd/language.json"
        ));
        let t = EmbeddingTable::load(path).unwrap();
        assert_eq!((t.dim, t.entries.len()), (384, 11));
        let v = t.get("lower").unwrap().to_vec();
        assert_eq!(
            t.ground_embedding(&v, &HEIGHT).unwrap().hook.as_deref(),
            Some("lower")
        );
        // A blend of two entries is not a sentence the model was trained on.
        let mix: Vec<f32> = v
            .iter()
            .zip(t.get("higher").unwrap())
            .map(|(a, b)| a + b)
            .collect();
        assert!(matches!(
            t.ground_embedding(&mix, &HEIGHT),
            Err(LanguageError::BadEmbedding(_))
        ));
        assert!(t.ground_embedding(&v[..100], &HEIGHT).is_err());
        let tilted = t.get("tilted").unwrap().to_vec();
        assert!(matches!(
            t.ground_embedding(&tilted, &HEIGHT),
            Err(LanguageError::HookNotOnRack { .. })
        ));
    }
}
