//! A questionnaire's answers checked against its items: a scale's number in
//! its range, a text of at most [`MAX_TEXT`] characters, a choice among its
//! options (several as a JSON array); and whether an attention check's
//! answer is the one it expects.

use std::collections::HashSet;

use tandem_datastore::study::Answer;
use tandem_proto::v1;
use tandem_wire::study::item_kind;

use crate::error::Invalid;

/// The longest free-text answer, in characters.
pub const MAX_TEXT: usize = 2000;

fn invalid(item: &str, why: impl std::fmt::Display) -> Invalid {
    Invalid::new(format_args!("{item:?}"), why)
}

/// The answer to each of `items` in `answers`, checked; every item needs
/// one (a text item's may be empty, a multiple choice's may pick none), and
/// an answer to no item is refused.
///
/// # Errors
/// [`Invalid`], naming the item.
pub fn checked(
    items: &[v1::QuestionnaireItem],
    answers: &v1::Answers,
) -> Result<Vec<(String, Answer)>, Invalid> {
    let mut out = Vec::with_capacity(items.len());
    for item in items {
        let id = item.id.as_str();
        let kind = item_kind(item);
        let answer = match kind {
            v1::ItemKind::Scale | v1::ItemKind::Unspecified => {
                let &value = answers
                    .values
                    .get(id)
                    .ok_or_else(|| Invalid(format!("no answer to {id:?}")))?;
                if !(item.min..=item.max).contains(&value) {
                    return Err(invalid(
                        id,
                        format!("{value} is outside {}..={}", item.min, item.max),
                    ));
                }
                Answer::Scale(value)
            }
            v1::ItemKind::Text | v1::ItemKind::Choice | v1::ItemKind::Choices => {
                let text = answers
                    .texts
                    .get(id)
                    .ok_or_else(|| Invalid(format!("no answer to {id:?}")))?;
                check_text(item, kind, text)?;
                Answer::Text(text.clone())
            }
        };
        out.push((item.id.clone(), answer));
    }
    let known = |k: &&String| items.iter().any(|i| &i.id == *k);
    if let Some(other) = answers
        .values
        .keys()
        .chain(answers.texts.keys())
        .find(|k| !known(k))
    {
        return Err(Invalid(format!(
            "{:?} is not an item of the questionnaire",
            other.chars().take(64).collect::<String>()
        )));
    }
    Ok(out)
}

fn check_text(item: &v1::QuestionnaireItem, kind: v1::ItemKind, text: &str) -> Result<(), Invalid> {
    let id = item.id.as_str();
    match kind {
        v1::ItemKind::Choice if !item.options.iter().any(|o| o == text) => {
            Err(invalid(id, "not one of the options"))
        }
        v1::ItemKind::Choices => {
            let picked: Vec<String> = serde_json::from_str(text)
                .map_err(|_| invalid(id, "a JSON array of the options picked"))?;
            let mut seen = HashSet::new();
            for p in &picked {
                if !item.options.contains(p) {
                    return Err(invalid(id, format!("{p:?} is not one of the options")));
                }
                if !seen.insert(p) {
                    return Err(invalid(id, format!("{p:?} picked twice")));
                }
            }
            Ok(())
        }
        _ if text.chars().count() > MAX_TEXT => {
            Err(invalid(id, format!("at most {MAX_TEXT} characters")))
        }
        _ => Ok(()),
    }
}

/// Whether `answer` is the one attention check `item` expects (none for an
/// item that is no check): a scale's number, the option, or the text with
/// its case and outer spaces ignored; for a multiple choice, exactly the
/// options listed in `expect` (a JSON array) in any order.
pub fn attention(item: &v1::QuestionnaireItem, answer: &Answer) -> Option<bool> {
    if item.expect.is_empty() {
        return None;
    }
    Some(match answer {
        Answer::Scale(n) => item.expect.parse::<u32>().is_ok_and(|e| e == *n),
        Answer::Text(t) if item_kind(item) == v1::ItemKind::Choices => {
            let set = |s: &str| {
                serde_json::from_str::<Vec<String>>(s)
                    .ok()
                    .map(|v| v.into_iter().collect::<HashSet<_>>())
            };
            set(t).is_some() && set(t) == set(&item.expect)
        }
        Answer::Text(t) => t.trim().to_lowercase() == item.expect.trim().to_lowercase(),
    })
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    fn item(id: &str, kind: v1::ItemKind, options: &[&str], expect: &str) -> v1::QuestionnaireItem {
        v1::QuestionnaireItem {
            id: id.into(),
            text: "?".into(),
            min: 1,
            max: 5,
            kind: kind as i32,
            options: options.iter().map(|o| (*o).to_owned()).collect(),
            expect: expect.into(),
            ..v1::QuestionnaireItem::default()
        }
    }

    fn answers(values: &[(&str, u32)], texts: &[(&str, &str)]) -> v1::Answers {
        v1::Answers {
            values: values
                .iter()
                .map(|(k, v)| ((*k).to_owned(), *v))
                .collect::<HashMap<_, _>>(),
            texts: texts
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect(),
        }
    }

    fn items() -> Vec<v1::QuestionnaireItem> {
        vec![
            item("trust", v1::ItemKind::Unspecified, &[], ""),
            item("why", v1::ItemKind::Text, &[], ""),
            item("colour", v1::ItemKind::Choice, &["red", "green"], "green"),
            item("used", v1::ItemKind::Choices, &["keys", "pad", "mouse"], ""),
        ]
    }

    #[test]
    fn each_kind_takes_its_own_answer() {
        let given = answers(
            &[("trust", 4)],
            &[
                ("why", ""),
                ("colour", "green"),
                ("used", r#"["pad", "keys"]"#),
            ],
        );
        let got = checked(&items(), &given).unwrap();
        assert_eq!(
            got,
            vec![
                ("trust".to_owned(), Answer::Scale(4)),
                ("why".to_owned(), Answer::Text(String::new())),
                ("colour".to_owned(), Answer::Text("green".into())),
                ("used".to_owned(), Answer::Text(r#"["pad", "keys"]"#.into())),
            ]
        );
    }

    /// Scale answers, text answers, and the item the refusal must name.
    type Case<'a> = (&'a [(&'a str, u32)], Vec<(&'a str, &'a str)>, &'a str);

    #[test]
    fn a_wrong_or_missing_answer_is_refused_naming_its_item() {
        let ok = [("why", "fine"), ("colour", "red"), ("used", "[]")];
        let long = "x".repeat(MAX_TEXT + 1);
        let cases: [Case; 7] = [
            (&[("trust", 9)], ok.to_vec(), "trust"),
            (&[], ok.to_vec(), "trust"),
            (
                &[("trust", 3)],
                vec![("why", "a"), ("colour", "blue"), ("used", "[]")],
                "colour",
            ),
            (
                &[("trust", 3)],
                vec![("why", "a"), ("colour", "red"), ("used", r#"["hands"]"#)],
                "used",
            ),
            (
                &[("trust", 3)],
                vec![
                    ("why", "a"),
                    ("colour", "red"),
                    ("used", r#"["pad", "pad"]"#),
                ],
                "used",
            ),
            (
                &[("trust", 3)],
                vec![("why", &long), ("colour", "red"), ("used", "[]")],
                "why",
            ),
            (&[("trust", 3), ("extra", 1)], ok.to_vec(), "extra"),
        ];
        for (values, texts, named) in cases {
            // An `Invalid`: INVALID_ARGUMENT on the wire (status.rs).
            let e = checked(&items(), &answers(values, &texts))
                .unwrap_err()
                .to_string();
            assert!(e.contains(named), "{named}: {e}");
        }
    }

    #[test]
    fn an_attention_check_says_whether_it_got_its_answer() {
        let colour = item("colour", v1::ItemKind::Choice, &["red", "green"], "green");
        assert_eq!(
            attention(&colour, &Answer::Text("green".into())),
            Some(true)
        );
        assert_eq!(attention(&colour, &Answer::Text("red".into())), Some(false));
        let scale = item("press", v1::ItemKind::Scale, &[], "2");
        assert_eq!(attention(&scale, &Answer::Scale(2)), Some(true));
        assert_eq!(attention(&scale, &Answer::Scale(3)), Some(false));
        let word = item("word", v1::ItemKind::Text, &[], "Timber");
        assert_eq!(
            attention(&word, &Answer::Text(" timber ".into())),
            Some(true)
        );
        let used = item(
            "used",
            v1::ItemKind::Choices,
            &["a", "b", "c"],
            r#"["a", "c"]"#,
        );
        assert_eq!(
            attention(&used, &Answer::Text(r#"["c", "a"]"#.into())),
            Some(true)
        );
        assert_eq!(
            attention(&used, &Answer::Text(r#"["a"]"#.into())),
            Some(false)
        );
        let plain = item("trust", v1::ItemKind::Scale, &[], "");
        assert_eq!(attention(&plain, &Answer::Scale(2)), None);
    }
}
