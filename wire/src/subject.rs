//! What an audit line or an alert is about, read from its `kind:id` text
//! once, so a page links it without taking strings apart.

use serde::{Deserialize, Serialize};
use std::fmt;

/// What an audit line or an alert is about. It travels and is stored as
/// `kind:id` (`analysis:3`, `plan:plan-4`, `robot:2`, `command:7`,
/// `alert:5`, `room:1`, `watch:2`, `user:ana`), or as other words
/// (`session`, `everyone`, `channel:phones`), kept as they are.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Subject {
    /// An analysis, by id.
    Analysis(i64),
    /// A plan, by its id (`plan-<analysis id>`).
    Plan(String),
    /// A robot, by id.
    Robot(i64),
    /// A queued command, by id.
    Command(i64),
    /// An alert, by id.
    Alert(i64),
    /// A room, by id.
    Room(i64),
    /// A watch, by id.
    Watch(i64),
    /// An account, by name.
    User(String),
    /// Anything else, in its own words.
    Other(String),
}

impl Subject {
    /// The analysis whose page shows it: the analysis itself, or the one a
    /// plan was made from.
    pub fn analysis(&self) -> Option<i64> {
        match self {
            Subject::Analysis(id) => Some(*id),
            Subject::Plan(p) => p.strip_prefix("plan-")?.parse().ok(),
            _ => None,
        }
    }
}

impl fmt::Display for Subject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Subject::Analysis(id) => write!(f, "analysis:{id}"),
            Subject::Plan(id) => write!(f, "plan:{id}"),
            Subject::Robot(id) => write!(f, "robot:{id}"),
            Subject::Command(id) => write!(f, "command:{id}"),
            Subject::Alert(id) => write!(f, "alert:{id}"),
            Subject::Room(id) => write!(f, "room:{id}"),
            Subject::Watch(id) => write!(f, "watch:{id}"),
            Subject::User(name) => write!(f, "user:{name}"),
            Subject::Other(text) => f.write_str(text),
        }
    }
}

impl From<&str> for Subject {
    fn from(text: &str) -> Self {
        let Some((kind, id)) = text.split_once(':') else {
            return Subject::Other(text.to_owned());
        };
        let number = id.parse::<i64>().ok().filter(|_| !id.starts_with('+'));
        match (kind, number) {
            ("analysis", Some(n)) => Subject::Analysis(n),
            ("robot", Some(n)) => Subject::Robot(n),
            ("command", Some(n)) => Subject::Command(n),
            ("alert", Some(n)) => Subject::Alert(n),
            ("room", Some(n)) => Subject::Room(n),
            ("watch", Some(n)) => Subject::Watch(n),
            ("plan", _) if !id.is_empty() => Subject::Plan(id.to_owned()),
            ("user", _) if !id.is_empty() => Subject::User(id.to_owned()),
            _ => Subject::Other(text.to_owned()),
        }
    }
}

impl From<String> for Subject {
    fn from(text: String) -> Self {
        Subject::from(text.as_str())
    }
}

impl Serialize for Subject {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Subject {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Subject::from(String::deserialize(d)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_subject_is_its_text_and_back() {
        for (text, subject) in [
            ("analysis:3", Subject::Analysis(3)),
            ("plan:plan-4", Subject::Plan("plan-4".into())),
            ("robot:2", Subject::Robot(2)),
            ("command:7", Subject::Command(7)),
            ("alert:5", Subject::Alert(5)),
            ("room:1", Subject::Room(1)),
            ("watch:9", Subject::Watch(9)),
            ("user:ana", Subject::User("ana".into())),
            ("session", Subject::Other("session".into())),
            ("channel:phones", Subject::Other("channel:phones".into())),
            // Not a number where one belongs: kept in its own words.
            ("robot:two", Subject::Other("robot:two".into())),
            ("robot:+2", Subject::Other("robot:+2".into())),
            ("plan:", Subject::Other("plan:".into())),
        ] {
            assert_eq!(Subject::from(text), subject, "{text}");
            assert_eq!(subject.to_string(), text);
            let json = serde_json::to_string(&subject).expect("json");
            assert_eq!(json, format!("{text:?}"));
            assert_eq!(
                serde_json::from_str::<Subject>(&json).expect("back"),
                subject
            );
        }
        assert_eq!(Subject::Plan("plan-12".into()).analysis(), Some(12));
        assert_eq!(Subject::Analysis(4).analysis(), Some(4));
        assert_eq!(Subject::Plan("other".into()).analysis(), None);
        assert_eq!(Subject::Robot(4).analysis(), None);
    }
}
