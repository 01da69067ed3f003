//! Who did what an audit line records, read from its text once.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Who acted. It travels and is stored as `user:NAME`, `robot:ID`,
/// `watch:ID`, `mars`
/// (MARS itself: a sweep, a watch, a held plan), or as other words kept as
/// they are (`system` for what the server's setup did, an upgrade's note).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Actor {
    /// A person, by account name.
    User(String),
    /// A robot, by id.
    Robot(i64),
    /// A watch of a room, by id (what it saw raised or settled an alert).
    Watch(i64),
    /// MARS itself.
    Mars,
    /// Anything else, in its own words.
    Other(String),
}

impl Actor {
    /// A person, by account name.
    pub fn user(name: &str) -> Self {
        Actor::User(name.to_owned())
    }
}

impl fmt::Display for Actor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Actor::User(name) => write!(f, "user:{name}"),
            Actor::Robot(id) => write!(f, "robot:{id}"),
            Actor::Watch(id) => write!(f, "watch:{id}"),
            Actor::Mars => f.write_str("mars"),
            Actor::Other(text) => f.write_str(text),
        }
    }
}

impl From<&str> for Actor {
    fn from(text: &str) -> Self {
        if text == "mars" {
            return Actor::Mars;
        }
        match text.split_once(':') {
            Some(("user", name)) if !name.is_empty() => Actor::User(name.to_owned()),
            Some((kind @ ("robot" | "watch"), id)) if !id.starts_with('+') => {
                match (kind, id.parse()) {
                    ("robot", Ok(n)) => Actor::Robot(n),
                    (_, Ok(n)) => Actor::Watch(n),
                    (_, Err(_)) => Actor::Other(text.to_owned()),
                }
            }
            _ => Actor::Other(text.to_owned()),
        }
    }
}

impl From<String> for Actor {
    fn from(text: String) -> Self {
        Actor::from(text.as_str())
    }
}

impl From<&String> for Actor {
    fn from(text: &String) -> Self {
        Actor::from(text.as_str())
    }
}

impl Serialize for Actor {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Actor {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Actor::from(String::deserialize(d)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_actor_is_its_text_and_back() {
        for (text, actor) in [
            ("user:ana", Actor::User("ana".into())),
            ("robot:2", Actor::Robot(2)),
            ("watch:4", Actor::Watch(4)),
            ("mars", Actor::Mars),
            ("system", Actor::Other("system".into())),
            // Not a number where one belongs, or no name: kept in its own words.
            ("robot:two", Actor::Other("robot:two".into())),
            ("robot:+2", Actor::Other("robot:+2".into())),
            ("user:", Actor::Other("user:".into())),
            ("ana", Actor::Other("ana".into())),
        ] {
            assert_eq!(Actor::from(text), actor, "{text}");
            assert_eq!(actor.to_string(), text);
            let json = serde_json::to_string(&actor).expect("json");
            assert_eq!(json, format!("{text:?}"));
            assert_eq!(serde_json::from_str::<Actor>(&json).expect("back"), actor);
        }
    }
}
