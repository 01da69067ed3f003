//! Statements with named binds. A statement's SQL names its values
//! (`:robot`, `:now`); a bind list, a struct made with [`binds!`], holds
//! them typed, in the order of its fields. The statement is read once:
//! each name becomes the position of its value among the names it uses,
//! and the text sqlx runs numbers them `$1`, `$2`, .. from any offset, so
//! the queue's writer and batcher can join several requests of one
//! statement, each with its own values, without rewriting SQL text.

/// One value bound to a statement.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Arg {
    Int(i64),
    Text(String),
    Null,
}

impl From<i64> for Arg {
    fn from(v: i64) -> Self {
        Arg::Int(v)
    }
}

impl From<String> for Arg {
    fn from(v: String) -> Self {
        Arg::Text(v)
    }
}

impl From<&str> for Arg {
    fn from(v: &str) -> Self {
        Arg::Text(v.to_owned())
    }
}

impl From<Option<String>> for Arg {
    fn from(v: Option<String>) -> Self {
        v.map_or(Arg::Null, Arg::Text)
    }
}

/// Binds `args`, in order, to `query`.
pub(crate) fn bind_all<'q>(
    mut query: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>>,
    args: &[Arg],
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>> {
    for a in args {
        query = match a {
            Arg::Int(v) => query.bind(*v),
            Arg::Text(v) => query.bind(v.clone()),
            Arg::Null => query.bind(None::<String>),
        };
    }
    query
}

/// A bind list: its field names in order, and their values in that order.
pub(crate) trait Binds {
    /// The field names, as the statements name them.
    const NAMES: &'static [&'static str];
    /// The values, in the order of [`Binds::NAMES`].
    fn values(self) -> Vec<Arg>;
}

/// A struct of typed binds and its [`Binds`]: each field is a value a
/// statement may name as `:field`.
macro_rules! binds {
    ($(#[$meta:meta])* $vis:vis struct $name:ident { $($(#[$fmeta:meta])* $field:ident: $ty:ty,)* }) => {
        $(#[$meta])*
        $vis struct $name { $($(#[$fmeta])* $field: $ty,)* }

        impl $crate::statement::Binds for $name {
            const NAMES: &'static [&'static str] = &[$(stringify!($field)),*];
            fn values(self) -> Vec<$crate::statement::Arg> {
                vec![$(self.$field.into()),*]
            }
        }
    };
}
pub(crate) use binds;

/// One piece of a statement's text.
#[derive(Debug, Clone, PartialEq)]
enum Part {
    Text(String),
    /// The value at this position among those the statement uses, from 0.
    Bind(usize),
}

/// A statement read once: its text cut at its binds, and which values of
/// its bind list it uses, in the order of their positions.
#[derive(Debug)]
pub(crate) struct Statement {
    parts: Vec<Part>,
    /// Indices into the bind list's values, by position.
    used: Vec<usize>,
    /// The text numbered from `$1`.
    sql: String,
    /// Names in the text that are not in the bind list (a statement with
    /// one is wrong; the unit tests check every statement has none).
    #[cfg_attr(not(test), allow(dead_code))]
    unknown: Vec<String>,
}

impl Statement {
    /// Reads `sql`, whose binds are `:name`s from `names`. A `::` (a cast)
    /// and anything inside a quoted string are text.
    pub(crate) fn new(sql: &str, names: &[&str]) -> Self {
        let mut parts = Vec::new();
        let mut used: Vec<usize> = Vec::new();
        let mut unknown = Vec::new();
        let mut text = String::new();
        let mut rest = sql;
        while let Some(c) = rest.chars().next() {
            match c {
                '\'' => {
                    // A quoted string up to its closing quote ('' is a quote inside).
                    let end = rest[1..].find('\'').map_or(rest.len(), |i| i + 2);
                    text.push_str(&rest[..end]);
                    rest = &rest[end..];
                }
                ':' if rest[1..].starts_with(':') => {
                    text.push_str("::");
                    rest = &rest[2..];
                }
                ':' if rest[1..].starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') => {
                    let len = rest[1..]
                        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                        .unwrap_or(rest.len() - 1);
                    let name = &rest[1..1 + len];
                    match names.iter().position(|n| *n == name) {
                        Some(index) => {
                            let at = used.iter().position(|u| *u == index).unwrap_or_else(|| {
                                used.push(index);
                                used.len() - 1
                            });
                            parts.push(Part::Text(std::mem::take(&mut text)));
                            parts.push(Part::Bind(at));
                        }
                        None => {
                            unknown.push(name.to_owned());
                            text.push_str(&rest[..1 + len]);
                        }
                    }
                    rest = &rest[1 + len..];
                }
                _ => {
                    text.push(c);
                    rest = &rest[c.len_utf8()..];
                }
            }
        }
        parts.push(Part::Text(text));
        let mut s = Statement {
            parts,
            used,
            sql: String::new(),
            unknown,
        };
        s.sql = s.numbered(0);
        s
    }

    /// The statement of the bind list `B`.
    pub(crate) fn of<B: Binds>(sql: &str) -> Self {
        Self::new(sql, B::NAMES)
    }

    /// The text, its binds numbered from `$1`.
    pub(crate) fn sql(&self) -> &str {
        &self.sql
    }

    /// Its identity: requests of one statement are joined.
    pub(crate) fn key(&self) -> usize {
        std::ptr::from_ref(self) as usize
    }

    /// How many values one request of it binds.
    pub(crate) fn width(&self) -> usize {
        self.used.len()
    }

    /// The text with its binds numbered from `$(offset + 1)`: the place of a
    /// request after `offset` values of the requests before it.
    pub(crate) fn numbered(&self, offset: usize) -> String {
        let mut out = String::new();
        for p in &self.parts {
            match p {
                Part::Text(t) => out.push_str(t),
                Part::Bind(i) => {
                    out.push('$');
                    out.push_str(&(offset + i + 1).to_string());
                }
            }
        }
        out
    }

    /// The values it binds, in order, taken from a bind list's.
    pub(crate) fn args(&self, binds: impl Binds) -> Vec<Arg> {
        let mut values: Vec<Option<Arg>> = binds.values().into_iter().map(Some).collect();
        self.used
            .iter()
            .map(|i| {
                values
                    .get_mut(*i)
                    .and_then(Option::take)
                    .unwrap_or(Arg::Null)
            })
            .collect()
    }

    /// Names in its text that its bind list does not have.
    #[cfg(test)]
    pub(crate) fn unknown(&self) -> &[String] {
        &self.unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    binds! {
        struct Two {
            robot: i64,
            now: i64,
            hash: Option<String>,
        }
    }

    #[test]
    fn names_become_positions_in_order_of_first_use() {
        let s = Statement::of::<Two>(
            "UPDATE t SET a = :now WHERE r = :robot AND n < :now AND s = 'a :robot here' AND x::TEXT = 'y'",
        );
        assert_eq!(
            s.sql(),
            "UPDATE t SET a = $1 WHERE r = $2 AND n < $1 AND s = 'a :robot here' AND x::TEXT = 'y'"
        );
        assert_eq!(s.width(), 2);
        assert!(s.unknown().is_empty());
        assert_eq!(
            s.args(Two {
                robot: 7,
                now: 100,
                hash: None
            }),
            vec![Arg::Int(100), Arg::Int(7)]
        );
    }

    #[test]
    fn a_request_after_others_binds_past_their_values() {
        let s = Statement::of::<Two>("SELECT :robot, :hash, :robot");
        assert_eq!(s.numbered(2), "SELECT $3, $4, $3");
        assert_eq!(
            s.args(Two {
                robot: 1,
                now: 2,
                hash: Some("h".into())
            }),
            vec![Arg::Int(1), Arg::Text("h".into())]
        );
    }

    #[test]
    fn a_name_the_list_lacks_is_reported_and_left_as_text() {
        let s = Statement::of::<Two>("SELECT :robot, :nobody");
        assert_eq!(s.unknown(), ["nobody".to_owned()]);
        assert_eq!(s.sql(), "SELECT $1, :nobody");
    }
}
