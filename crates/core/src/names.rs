//! The one name table of a closed enum: parsing a name, naming a value, and the error that
//! lists the valid names (ARCHITECTURE.md, principle 2).
//!
//! ```
//! use inlay_core::names::NameTable;
//!
//! #[derive(Clone, Copy, Debug, PartialEq)]
//! enum Shade { Light, Dark }
//! const SHADES: NameTable<Shade> =
//!     NameTable::new("shade", &[("light", Shade::Light), ("dark", Shade::Dark)]).ignore_case();
//!
//! assert_eq!(SHADES.lookup(" Dark ").unwrap(), Shade::Dark);
//! assert_eq!(SHADES.name_of(Shade::Light), "light");
//! assert_eq!(
//!     SHADES.lookup("grey").unwrap_err().to_string(),
//!     "unknown shade \"grey\" (valid: light, dark)"
//! );
//! ```

/// Names of the values of a closed enum, in the order they are listed to users. A value may
/// have several names (aliases such as `jpg` / `jpeg`); the first one is its own name.
#[derive(Clone, Copy, Debug)]
pub struct NameTable<T: 'static> {
    /// What a name names, for messages (`"mapping"`, `"pass"`, `"format"`).
    pub what: &'static str,
    /// `(name, value)` pairs; names are lower case when the table ignores case.
    pub entries: &'static [(&'static str, T)],
    /// True when lookups compare names without regard to ASCII case.
    pub ignore_case: bool,
}

impl<T: 'static> NameTable<T> {
    /// A table whose lookups are case-sensitive.
    pub const fn new(what: &'static str, entries: &'static [(&'static str, T)]) -> Self {
        Self { what, entries, ignore_case: false }
    }

    /// The same table with case-insensitive lookups.
    pub const fn ignore_case(self) -> Self {
        Self { what: self.what, entries: self.entries, ignore_case: true }
    }

    /// Every valid name, joined with ", " (what the error lists).
    pub fn valid(&self) -> String {
        self.names().collect::<Vec<_>>().join(", ")
    }

    /// The valid names in table order.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.entries.iter().map(|(n, _)| *n)
    }

    /// The `(name, value)` pairs in table order.
    pub fn iter(&self) -> std::slice::Iter<'static, (&'static str, T)> {
        self.entries.iter()
    }
}

impl<T: Copy + PartialEq + 'static> NameTable<T> {
    /// The value called `name` (surrounding white space ignored, and ASCII case when the
    /// table says so); the error keeps `name` as given and lists the valid names.
    pub fn lookup(&self, name: &str) -> Result<T, UnknownName> {
        let key = name.trim();
        self.entries
            .iter()
            .find(|(n, _)| if self.ignore_case { n.eq_ignore_ascii_case(key) } else { *n == key })
            .map(|(_, v)| *v)
            .ok_or_else(|| UnknownName { what: self.what, name: name.to_string(), valid: self.valid() })
    }

    /// The first name of `value`; `"?"` when the table lacks it (a table missing a variant is
    /// a bug its round-trip test catches).
    pub fn name_of(&self, value: T) -> &'static str {
        self.entries.iter().find(|(_, v)| *v == value).map_or("?", |(n, _)| n)
    }
}

impl<T: 'static> IntoIterator for NameTable<T> {
    type Item = &'static (&'static str, T);
    type IntoIter = std::slice::Iter<'static, (&'static str, T)>;
    fn into_iter(self) -> Self::IntoIter {
        self.entries.iter()
    }
}

impl<T: 'static> IntoIterator for &NameTable<T> {
    type Item = &'static (&'static str, T);
    type IntoIter = std::slice::Iter<'static, (&'static str, T)>;
    fn into_iter(self) -> Self::IntoIter {
        self.entries.iter()
    }
}

/// A name that is not in a closed set; the message lists the valid names.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {name:?} (valid: {valid})")]
pub struct UnknownName {
    /// What the name should have named (`"mapping"`, `"pass"`, …).
    pub what: &'static str,
    /// The name given.
    pub name: String,
    /// The valid names, joined with ", ".
    pub valid: String,
}

/// Turns serde's `unknown field `x`, expected one of `a`, `b`` at key path `path` (as
/// serde_path_to_error prints it) into the unknown key's path (`path.x`) and
/// `unknown key (valid: a, b)`, the way every strict file reader words it; None for any other
/// message.
pub fn unknown_key(path: &str, message: &str) -> Option<(String, String)> {
    let rest = message.strip_prefix("unknown field `")?;
    let (name, expected) = rest.split_once('`')?;
    let valid: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
    let valid = if valid.is_empty() { "none".to_string() } else { valid.join(", ") };
    // serde_path_to_error's path may or may not end at the unknown key already.
    let ends_with_name = path == name || path.ends_with(&format!(".{name}"));
    let key = match path {
        _ if ends_with_name => path.to_string(),
        "" | "." => name.to_string(),
        p => format!("{p}.{name}"),
    };
    Some((key, format!("unknown key (valid: {valid})")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Abc {
        A,
        B,
    }

    const EXACT: NameTable<Abc> = NameTable::new("letter", &[("a", Abc::A), ("b", Abc::B), ("bee", Abc::B)]);

    #[test]
    fn lookup_trims_and_respects_case_setting() {
        assert_eq!(EXACT.lookup(" bee\n").unwrap(), Abc::B);
        assert!(EXACT.lookup("A").is_err());
        assert_eq!(EXACT.ignore_case().lookup("A").unwrap(), Abc::A);
    }

    #[test]
    fn first_name_is_the_name_and_error_lists_all() {
        assert_eq!(EXACT.name_of(Abc::B), "b");
        let e = EXACT.lookup("c").unwrap_err();
        assert_eq!(e.to_string(), "unknown letter \"c\" (valid: a, b, bee)");
        assert_eq!(EXACT.into_iter().count(), 3);
    }

    #[test]
    fn serde_messages_become_key_and_valid_list() {
        let (k, m) = unknown_key("", "unknown field `objekts`, expected one of `camera`, `objects`").unwrap();
        assert_eq!((k.as_str(), m.as_str()), ("objekts", "unknown key (valid: camera, objects)"));
        let (k, m) = unknown_key("ground", "unknown field `bogus`, expected `z`").unwrap();
        assert_eq!((k.as_str(), m.as_str()), ("ground.bogus", "unknown key (valid: z)"));
        let (k, _) = unknown_key("ground.bogus", "unknown field `bogus`, expected `z`").unwrap();
        assert_eq!(k, "ground.bogus");
        let (_, m) = unknown_key("a", "unknown field `b`, there are no fields").unwrap();
        assert_eq!(m, "unknown key (valid: none)");
        assert!(unknown_key("a", "invalid type: string").is_none());
    }
}
