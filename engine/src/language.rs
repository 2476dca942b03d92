//! Instruction grounding (DESIGN §6, ../shared/notes/language.md).
//!
//! Grounding is deterministic: the instruction is normalised (case,
//! whitespace, punctuation), its template words are removed, and the one word
//! left — the slot — is an attribute ("higher", "top", "longest", "tilted",
//! "leftmost", "second", …) or a name the rack's owner gave a hook. Which hook
//! an attribute picks is decided from the hooks' geometry in the rack frame
//! ([`RackFacts`]), so it holds for any rack, the paper's five and ones never
//! seen. A slot that is no attribute ("red"), or an attribute no hook has
//! clearly enough ("higher" where the hooks differ by a centimetre), is
//! rejected with the instructions valid for that rack. Sentence embeddings
//! are *not* used to decide: measured with MiniLM, "red rack" is as close to
//! the vocabulary as some correct paraphrases.
//!
//! The paper's network is conditioned on a frozen sentence embedding of the
//! chosen hook's label, from the shipped table
//! `assets/weights/lhgd/language.json` (all-MiniLM-L6-v2; how it was made is
//! recorded in the file and in `tools/embed_instructions.py`); a rack-general
//! network on the hook itself ([`crate::model::hook_frame`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::geometry::{Real, Vec3};
use crate::scene::Rack;
use crate::scene::rack::Section;

/// The label meaning "any hook of the rack".
pub const ARBITRARY: &str = "arbitrary";

/// Words of the instruction template that carry no choice.
const TEMPLATE: &[&str] = &[
    "place", "put", "hang", "set", "move", "the", "a", "my", "this", "mug", "cup", "on", "onto", "to",
    "rack", "hook", "one", "please", "peg",
];

/// A hook property that orders the hooks of a rack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ordered {
    /// Mean height of the centreline (m).
    Height,
    /// Arc length of the centreline (m).
    Length,
    /// Position from left to right as seen from the rack's front (m).
    Lateral,
}

impl Ordered {
    /// How much the chosen hook must exceed every other one by (m): less,
    /// and a person looking at the rack would not call one "the higher".
    fn margin(self) -> Real {
        match self {
            Ordered::Height => 0.03,
            Ordered::Length => 0.02,
            Ordered::Lateral => 0.03,
        }
    }

    fn noun(self) -> &'static str {
        match self {
            Ordered::Height => "height",
            Ordered::Length => "length",
            Ordered::Lateral => "place from left to right (seen from the rack's front)",
        }
    }

    fn of(self, h: &HookFacts) -> Real {
        match self {
            Ordered::Height => h.height,
            Ordered::Length => h.length,
            Ordered::Lateral => h.lateral,
        }
    }
}

/// A hook property a hook has or has not.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Category {
    Tilted,
    Horizontal,
    Curved,
    Straight,
    Rectangular,
    Round,
}

/// Tilt (root segment's elevation) from which a hook is "tilted", and up to
/// which it is "horizontal" (degrees); between the two it is neither.
const TILTED_DEG: Real = 10.0;
const HORIZONTAL_DEG: Real = 5.0;
/// Turn between the first and the last segment from which a hook is
/// "curved", and up to which it is "straight" (degrees).
const CURVED_DEG: Real = 15.0;
const STRAIGHT_DEG: Real = 5.0;

impl Category {
    fn holds(self, h: &HookFacts) -> bool {
        match self {
            Category::Tilted => h.tilt_deg >= TILTED_DEG,
            Category::Horizontal => h.tilt_deg.abs() <= HORIZONTAL_DEG,
            Category::Curved => h.turn_deg >= CURVED_DEG,
            Category::Straight => h.turn_deg <= STRAIGHT_DEG,
            Category::Rectangular => h.rectangular,
            Category::Round => !h.rectangular,
        }
    }
}

/// What a descriptive word asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Meaning {
    /// The hook with the most (`true`) or least of a property.
    Most(Ordered, bool),
    Is(Category),
    /// The n-th hook from the left (seen from the front), 0-based.
    Nth(usize),
    Middle,
    Last,
    Any,
}

/// Words → meaning; the first word of each meaning is its canonical form
/// (what the list of valid instructions shows).
const WORDS: &[(&str, Meaning)] = {
    use Category::*;
    use Meaning::*;
    use Ordered::*;
    &[
        ("higher", Most(Height, true)),
        ("high", Most(Height, true)),
        ("highest", Most(Height, true)),
        ("upper", Most(Height, true)),
        ("uppermost", Most(Height, true)),
        ("top", Most(Height, true)),
        ("topmost", Most(Height, true)),
        ("lower", Most(Height, false)),
        ("low", Most(Height, false)),
        ("lowest", Most(Height, false)),
        ("bottom", Most(Height, false)),
        ("bottommost", Most(Height, false)),
        ("longer", Most(Length, true)),
        ("long", Most(Length, true)),
        ("longest", Most(Length, true)),
        ("shorter", Most(Length, false)),
        ("short", Most(Length, false)),
        ("shortest", Most(Length, false)),
        ("left", Most(Lateral, false)),
        ("leftmost", Most(Lateral, false)),
        ("left-most", Most(Lateral, false)),
        ("right", Most(Lateral, true)),
        ("rightmost", Most(Lateral, true)),
        ("right-most", Most(Lateral, true)),
        ("horizontal", Is(Horizontal)),
        ("level", Is(Horizontal)),
        ("tilted", Is(Tilted)),
        ("slanted", Is(Tilted)),
        ("inclined", Is(Tilted)),
        ("angled", Is(Tilted)),
        ("sloped", Is(Tilted)),
        ("rectangular", Is(Rectangular)),
        ("square", Is(Rectangular)),
        ("cylindrical", Is(Round)),
        ("round", Is(Round)),
        ("circular", Is(Round)),
        ("curved", Is(Curved)),
        ("bent", Is(Curved)),
        ("straight", Is(Straight)),
        ("first", Nth(0)),
        ("1st", Nth(0)),
        ("second", Nth(1)),
        ("2nd", Nth(1)),
        ("third", Nth(2)),
        ("3rd", Nth(2)),
        ("fourth", Nth(3)),
        ("4th", Nth(3)),
        ("middle", Middle),
        ("centre", Middle),
        ("center", Middle),
        ("last", Last),
        ("arbitrary", Any),
        ("any", Any),
        ("either", Any),
        ("whichever", Any),
    ]
};

/// What grounding knows of one hook: its geometry in the rack frame.
#[derive(Debug, Clone, PartialEq)]
pub struct HookFacts {
    /// The asset's label of the hook (the paper's "higher", a family's `hook_0`).
    pub label: String,
    /// Names the rack's owner gave it (`lhgd rack import`'s JSON: "blue").
    pub names: Vec<String>,
    pub height: Real,
    pub length: Real,
    pub tilt_deg: Real,
    pub turn_deg: Real,
    pub rectangular: bool,
    pub lateral: Real,
}

/// What grounding knows of a rack: its hooks' facts, in the rack's order.
#[derive(Debug, Clone, PartialEq)]
pub struct RackFacts {
    pub hooks: Vec<HookFacts>,
}

impl RackFacts {
    /// The facts of `rack`'s hooks. "Left" and "right" are as seen from the
    /// rack's front ([`Rack::right`]).
    pub fn of(rack: &Rack) -> RackFacts {
        let right = rack.right();
        let hooks = rack
            .hooks
            .iter()
            .enumerate()
            .map(|(i, h)| {
                let c = &h.centreline;
                let dir = |a: Vec3, b: Vec3| (b - a).normalize_or_zero();
                let first = dir(c[0], c[1]);
                let last = dir(c[c.len() - 2], c[c.len() - 1]);
                HookFacts {
                    label: h.label.clone(),
                    names: rack.hook_names(i).to_vec(),
                    height: c.iter().map(|p| p.z).sum::<Real>() / c.len() as Real,
                    length: h.length(),
                    tilt_deg: first.z.clamp(-1.0, 1.0).asin().to_degrees(),
                    turn_deg: first.dot(last).clamp(-1.0, 1.0).acos().to_degrees(),
                    rectangular: matches!(h.section, Section::Rect { .. }),
                    lateral: h.point_at(0.5).0.dot(right),
                }
            })
            .collect();
        RackFacts { hooks }
    }

    /// The hook a meaning picks, or why none.
    fn pick(&self, m: Meaning) -> Result<Option<usize>, Miss> {
        let n = self.hooks.len();
        match m {
            Meaning::Any => Ok(None),
            Meaning::Most(o, most) => {
                let sign = if most { 1.0 } else { -1.0 };
                let mut order: Vec<usize> = (0..n).collect();
                order.sort_by(|&a, &b| {
                    (sign * o.of(&self.hooks[b])).total_cmp(&(sign * o.of(&self.hooks[a])))
                });
                match order.as_slice() {
                    [] => Err(Miss::Absent("the rack has no hooks".into())),
                    [one] => Ok(Some(*one)),
                    [best, next, ..] => {
                        let gap = sign * (o.of(&self.hooks[*best]) - o.of(&self.hooks[*next]));
                        if gap >= o.margin() {
                            Ok(Some(*best))
                        } else {
                            Err(Miss::Absent(format!(
                                "its hooks' {} differ by {:.0} mm, less than the {:.0} mm that tell one apart",
                                o.noun(),
                                gap * 1e3,
                                o.margin() * 1e3
                            )))
                        }
                    }
                }
            }
            Meaning::Is(c) => {
                let with: Vec<usize> = (0..n).filter(|&i| c.holds(&self.hooks[i])).collect();
                match with.as_slice() {
                    [one] => Ok(Some(*one)),
                    [] => Err(Miss::Absent("none of its hooks is".into())),
                    many => Err(Miss::Several(many.len())),
                }
            }
            Meaning::Nth(_) | Meaning::Middle | Meaning::Last => {
                // The place asked for, when this rack has it.
                let place = match m {
                    Meaning::Nth(i) => Some(i),
                    Meaning::Middle if n % 2 == 1 && n >= 3 => Some(n / 2),
                    Meaning::Last if n >= 2 => Some(n - 1),
                    _ => None,
                };
                let Some(i) = place.filter(|&i| i < n) else {
                    return Err(Miss::Absent(format!(
                        "it has {n} hook{}",
                        if n == 1 { "" } else { "s" }
                    )));
                };
                let mut order: Vec<usize> = (0..n).collect();
                order.sort_by(|&a, &b| self.hooks[a].lateral.total_cmp(&self.hooks[b].lateral));
                let margin = Ordered::Lateral.margin();
                if order
                    .windows(2)
                    .any(|w| self.hooks[w[1]].lateral - self.hooks[w[0]].lateral < margin)
                {
                    return Err(Miss::Absent(
                        "its hooks are not side by side as seen from its front, so they have no order".into(),
                    ));
                }
                Ok(Some(order[i]))
            }
        }
    }

    /// The instructions that pick one hook (or any) on this rack, canonical
    /// words first, then the owner's names.
    pub fn valid(&self) -> Vec<String> {
        let mut seen: Vec<Meaning> = Vec::new();
        let mut out = Vec::new();
        for &(word, m) in WORDS {
            if seen.contains(&m) {
                continue;
            }
            seen.push(m);
            if m != Meaning::Any && self.pick(m).is_ok_and(|h| h.is_some()) {
                out.push(sentence(word));
            }
        }
        for h in &self.hooks {
            out.extend(h.names.iter().map(|n| sentence(n)));
        }
        out.push(sentence(ARBITRARY));
        out
    }
}

/// Why a meaning picks no hook.
enum Miss {
    /// No hook of the rack has it (or none clearly enough).
    Absent(String),
    /// Several hooks have it.
    Several(usize),
}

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
    #[error("\"{instruction}\" names the {label} hook, which this rack does not have ({why}); valid instructions for this rack: {}", valid.join(" | "))]
    HookNotOnRack {
        instruction: String,
        label: String,
        why: String,
        valid: Vec<String>,
    },
    #[error("instruction embedding: {0}")]
    BadEmbedding(String),
}

/// What an instruction means for one rack.
#[derive(Debug, Clone, PartialEq)]
pub struct Grounded {
    /// The index of the hook in the rack, or `None` for "any hook".
    pub hook: Option<usize>,
    /// The hook's label (what a sentence-conditioned model's table is keyed
    /// by), `"arbitrary"` when `hook` is `None`.
    pub label: String,
}

/// The sentence of a label (the form the table was embedded from).
pub fn sentence(label: &str) -> String {
    format!("place the mug on the {label} rack")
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

/// Ground `instruction` against a rack: the one descriptive word left after
/// the template words is an attribute ("higher", "leftmost", "second", …) or a
/// name the rack's owner gave a hook, and the hook it picks is decided from
/// the hooks' geometry ([`RackFacts`]).
pub fn ground(instruction: &str, rack: &RackFacts) -> Result<Grounded, LanguageError> {
    let words = normalise(instruction);
    let slots: Vec<&String> = words.iter().filter(|w| !TEMPLATE.contains(&w.as_str())).collect();
    let fail = |reason: String, suggestion: Option<String>| LanguageError::Ungrounded {
        instruction: instruction.to_string(),
        reason,
        suggestion,
        valid: rack.valid(),
    };
    let slot = match slots.as_slice() {
        [] => return Err(fail("it names no hook".into(), None)),
        [one] => one.as_str(),
        many => {
            let known = many
                .iter()
                .filter(|w| WORDS.iter().any(|(a, _)| *a == w.as_str()))
                .count();
            return Err(fail(
                format!(
                    "it has {} descriptive words ({}){}",
                    many.len(),
                    many.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
                    if known > 1 { "; name one hook" } else { "" }
                ),
                None,
            ));
        }
    };
    let grounded = |hook: Option<usize>| Grounded {
        hook,
        label: hook.map_or(ARBITRARY.to_string(), |h| rack.hooks[h].label.clone()),
    };
    if let Some(h) = rack.hooks.iter().position(|h| h.names.iter().any(|n| n == slot)) {
        return Ok(grounded(Some(h)));
    }
    let Some(&(_, meaning)) = WORDS.iter().find(|(a, _)| *a == slot) else {
        let names = rack.hooks.iter().flat_map(|h| h.names.iter().map(String::as_str));
        let suggestion = WORDS
            .iter()
            .map(|(a, _)| *a)
            .chain(names)
            .map(|a| (edit_distance(slot, a), a))
            .filter(|&(d, _)| d <= 2)
            .min_by_key(|&(d, _)| d)
            .map(|(_, a)| sentence(a));
        return Err(fail(format!("\"{slot}\" is not a hook attribute"), suggestion));
    };
    match rack.pick(meaning) {
        Ok(hook) => Ok(grounded(hook)),
        Err(Miss::Absent(why)) => Err(LanguageError::HookNotOnRack {
            instruction: instruction.to_string(),
            label: slot.to_string(),
            why,
            valid: rack.valid(),
        }),
        Err(Miss::Several(n)) => Err(fail(
            format!("{n} hooks of this rack are {slot}; name one by another attribute"),
            None,
        )),
    }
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
    /// [`EMBEDDING_MIN_COSINE`] of a table entry, whose sentence is then
    /// grounded on the rack as text would be.
    pub fn ground_embedding(&self, v: &[f32], rack: &RackFacts) -> Result<Grounded, LanguageError> {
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
        ground(&best.sentence, rack)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::rack::{HookParams, Mount, RackParams, standard_racks};

    fn paper(id: &str) -> Rack {
        let p = standard_racks().into_iter().find(|p| p.id == id).unwrap();
        Rack::generate(&p).unwrap()
    }

    fn facts(id: &str) -> RackFacts {
        RackFacts::of(&paper(id))
    }

    /// The label of the hook `instruction` picks on `rack`.
    fn picks(instruction: &str, rack: &RackFacts) -> Option<String> {
        ground(instruction, rack)
            .unwrap()
            .hook
            .map(|h| rack.hooks[h].label.clone())
    }

    #[test]
    fn the_vocabulary_and_its_paraphrases_ground() {
        let height = facts("rack_height");
        assert_eq!(
            picks("place the mug on the higher rack", &height).as_deref(),
            Some("higher")
        );
        for s in [
            "Place the mug on the UPPER rack.",
            "  put   the cup on the top hook ",
            "hang the mug on the highest one",
        ] {
            assert_eq!(picks(s, &height).as_deref(), Some("higher"), "{s}");
        }
        // "it" is not a template word: two descriptive words → rejected.
        assert!(ground("hang it low", &height).is_err());
        assert_eq!(
            ground("place the mug on the bottom rack", &height).unwrap().label,
            "lower"
        );
        let any = ground("place the mug on the arbitrary rack", &height).unwrap();
        assert_eq!((any.hook, any.label.as_str()), (None, ARBITRARY));
        assert_eq!(
            ground("place the mug on any rack", &facts("rack_curve"))
                .unwrap()
                .hook,
            None
        );
    }

    #[test]
    fn the_geometry_of_the_paper_racks_gives_their_labels() {
        for p in standard_racks() {
            let rack = RackFacts::of(&Rack::generate(&p).unwrap());
            for h in &p.hooks {
                assert_eq!(
                    picks(&sentence(&h.label), &rack).as_deref(),
                    Some(h.label.as_str()),
                    "{}: {}",
                    p.id,
                    h.label
                );
            }
            // Every rack's hooks leave toward +x (right) and −x (left), seen
            // from its front; the first from the post is the left one.
            for (said, hook) in [
                ("the right hook", 0),
                ("the leftmost hook", 1),
                ("the first hook", 1),
            ] {
                assert_eq!(
                    picks(said, &rack),
                    Some(p.hooks[hook].label.clone()),
                    "{}: {said}",
                    p.id
                );
            }
        }
    }

    /// A wall board with three hooks side by side: low and short on the left,
    /// high and long in the middle, tilted on the right.
    fn wall() -> Rack {
        let hook = |label: &str, height, length, tilt_deg, lateral| HookParams {
            label: label.into(),
            height,
            azimuth_deg: 0.0,
            tilt_deg,
            bend_deg: 0.0,
            length,
            section: Section::Round { radius: 0.005 },
            tip_deg: 0.0,
            lateral,
        };
        Rack::generate(&RackParams {
            id: "wall".into(),
            base_half: [0.0, 0.3, 0.0],
            post_radius: 0.01,
            post_height: 0.5,
            // Seen from the front (+x), +y is right: −0.15 is the left hook.
            hooks: vec![
                hook("b", 0.36, 0.16, 0.0, 0.0),
                hook("a", 0.20, 0.09, 0.0, -0.15),
                hook("c", 0.25, 0.12, 25.0, 0.15),
            ],
            mount: Mount::Wall,
        })
        .unwrap()
    }

    #[test]
    fn attributes_pick_hooks_of_a_rack_never_seen() {
        let rack = RackFacts::of(&wall());
        for (s, want) in [
            ("place the mug on the top hook", "b"),
            ("the lowest hook", "a"),
            ("the longest hook", "b"),
            ("the shortest hook", "a"),
            ("the leftmost hook", "a"),
            ("the right-most hook", "c"),
            ("the first hook", "a"),
            ("the second hook", "b"),
            ("the middle hook", "b"),
            ("the 3rd hook", "c"),
            ("the last hook", "c"),
            ("the tilted hook", "c"),
        ] {
            assert_eq!(picks(s, &rack).as_deref(), Some(want), "{s}");
        }
        // Two hooks are horizontal: the word picks none.
        let err = ground("the horizontal hook", &rack).unwrap_err();
        assert!(
            matches!(err, LanguageError::Ungrounded { .. }) && err.to_string().contains("2 hooks"),
            "{err}"
        );
        let err = ground("the fourth hook", &rack).unwrap_err();
        assert!(
            matches!(&err, LanguageError::HookNotOnRack { why, .. } if why.contains("3 hooks")),
            "{err}"
        );
        let valid = rack.valid();
        for s in [
            "higher", "lower", "longer", "left", "right", "first", "second", "third", "middle", "tilted",
        ] {
            assert!(valid.contains(&sentence(s)), "{s} missing from {valid:?}");
        }
        assert!(!valid.contains(&sentence("horizontal")), "{valid:?}");
    }

    #[test]
    fn hooks_that_differ_too_little_are_not_told_apart() {
        // rack_tilt: the tilted hook's centreline is 12 mm higher on average.
        let err = ground("the higher hook", &facts("rack_tilt")).unwrap_err();
        assert!(
            matches!(&err, LanguageError::HookNotOnRack { why, .. } if why.contains("less than the 30 mm")),
            "{err}"
        );
        // rack_height's hooks are equally long.
        assert!(matches!(
            ground("the longer hook", &facts("rack_height")),
            Err(LanguageError::HookNotOnRack { .. })
        ));
    }

    #[test]
    fn owners_names_ground_and_are_listed() {
        let mut rack = wall();
        rack.meta.hooks[2].names = vec!["blue".into()];
        let f = RackFacts::of(&rack);
        assert_eq!(picks("place the mug on the blue hook", &f).as_deref(), Some("c"));
        assert!(f.valid().contains(&sentence("blue")));
        let err = ground("the bleu hook", &f).unwrap_err().to_string();
        assert!(
            err.contains("did you mean \"place the mug on the blue rack\""),
            "{err}"
        );
    }

    #[test]
    fn the_red_rack_is_rejected_with_the_valid_list() {
        let err = ground("place the mug on the red rack", &facts("rack_height")).unwrap_err();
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
        let err = ground("place the mug on the hihger rack", &facts("rack_height"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("did you mean \"place the mug on the higher rack\""),
            "{err}"
        );
    }

    #[test]
    fn a_hook_of_another_rack_is_rejected() {
        let err = ground("place the mug on the tilted rack", &facts("rack_height")).unwrap_err();
        assert!(
            matches!(&err, LanguageError::HookNotOnRack { label, .. } if label == "tilted"),
            "{err}"
        );
        assert!(err.to_string().contains("place the mug on the lower rack"));
    }

    #[test]
    fn empty_and_ambiguous_instructions_are_rejected() {
        let height = facts("rack_height");
        assert!(ground("", &height).is_err());
        assert!(ground("place the mug on the rack", &height).is_err());
        let err = ground("place the mug on the higher lower rack", &height)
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
        let height = facts("rack_height");
        assert_eq!((t.dim, t.entries.len()), (384, 11));
        let v = t.get("lower").unwrap().to_vec();
        assert_eq!(t.ground_embedding(&v, &height).unwrap().label, "lower");
        // A blend of two entries is not a sentence the model was trained on.
        let mix: Vec<f32> = v
            .iter()
            .zip(t.get("higher").unwrap())
            .map(|(a, b)| a + b)
            .collect();
        assert!(matches!(
            t.ground_embedding(&mix, &height),
            Err(LanguageError::BadEmbedding(_))
        ));
        assert!(t.ground_embedding(&v[..100], &height).is_err());
        let tilted = t.get("tilted").unwrap().to_vec();
        assert!(matches!(
            t.ground_embedding(&tilted, &height),
            Err(LanguageError::HookNotOnRack { .. })
        ));
    }

    /// docs/WIRE.md's word table lists every word grounding knows, under
    /// the attribute it means (the ordinals share one row).
    #[test]
    fn the_wire_document_lists_every_word() {
        let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/WIRE.md")).unwrap();
        let rows: Vec<Vec<String>> = doc
            .lines()
            .skip_while(|l| !l.starts_with("| attribute | words |"))
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
            .collect();
        let listed: Vec<(String, String)> = rows
            .iter()
            .flat_map(|r| {
                r[2].split_whitespace()
                    .map(|w| (r[1].clone(), w.to_string()))
                    .collect::<Vec<_>>()
            })
            .collect();
        assert_eq!(listed.len(), WORDS.len(), "WIRE.md lists {listed:?}");
        for &(word, meaning) in WORDS {
            let (row, _) = listed
                .iter()
                .find(|(_, w)| w == word)
                .unwrap_or_else(|| panic!("WIRE.md lacks {word}"));
            // Every word of a row means what the row's first word means.
            let head = rows.iter().find(|r| &r[1] == row).unwrap()[2]
                .split_whitespace()
                .next()
                .unwrap()
                .to_string();
            let head_meaning = WORDS.iter().find(|(w, _)| *w == head).unwrap().1;
            let same = head_meaning == meaning
                || matches!(
                    (head_meaning, meaning),
                    (Meaning::Nth(0), Meaning::Nth(_) | Meaning::Middle | Meaning::Last)
                );
            assert!(same, "WIRE.md puts {word} under {row}");
        }
    }
}
