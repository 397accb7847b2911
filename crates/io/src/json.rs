//! JSON output that refuses non-finite numbers. `serde_json` writes NaN and ±∞ as `null`,
//! which reads back as a missing value; an artifact holding one is a failed computation, so
//! the writer names the key where it sits instead.

use std::fmt;

use serde::ser::{self, Serialize};

/// A non-finite number found while serialising; `key` is its path (`intrinsics.k[0][2]`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: non-finite number {value} (not written)")]
pub struct NonFinite {
    /// Where the number sits, as a dotted key path with indices.
    pub key: String,
    /// The number as printed (`NaN`, `inf`, `-inf`).
    pub value: String,
}

/// Pretty JSON of `value` with a final newline, or the first non-finite number's key.
pub fn to_json_pretty(value: &impl Serialize) -> Result<String, JsonError> {
    check_finite(value)?;
    Ok(serde_json::to_string_pretty(value).map_err(JsonError::Serde)? + "\n")
}

/// Why a value could not be written as JSON.
#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    /// A NaN or infinite number.
    #[error(transparent)]
    NonFinite(#[from] NonFinite),
    /// serde_json refused the value (a map with non-string keys, …).
    #[error("{0}")]
    Serde(serde_json::Error),
}

/// Checks that every floating-point number in `value` is finite.
pub fn check_finite(value: &impl Serialize) -> Result<(), NonFinite> {
    let mut c = Checker { path: Vec::new(), found: None };
    // The checker's only error is the non-finite number it records.
    let _ = value.serialize(&mut c);
    c.found.map_or(Ok(()), Err)
}

enum Seg {
    Key(String),
    Index(usize),
}

struct Checker {
    path: Vec<Seg>,
    found: Option<NonFinite>,
}

/// The checker's error: it stops at the first non-finite number.
#[derive(Debug)]
struct Stop;

impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("non-finite number")
    }
}
impl std::error::Error for Stop {}
impl ser::Error for Stop {
    fn custom<T: fmt::Display>(_: T) -> Self {
        Stop
    }
}

impl Checker {
    fn float(&mut self, v: f64) -> Result<(), Stop> {
        if v.is_finite() {
            return Ok(());
        }
        let mut key = String::new();
        for s in &self.path {
            match s {
                Seg::Key(k) if key.is_empty() => key.push_str(k),
                Seg::Key(k) => {
                    key.push('.');
                    key.push_str(k);
                }
                Seg::Index(i) => key.push_str(&format!("[{i}]")),
            }
        }
        if key.is_empty() {
            key.push_str("(value)");
        }
        self.found = Some(NonFinite { key, value: format!("{v}") });
        Err(Stop)
    }
}

/// A compound (sequence, map, struct) being walked; counts its elements for the path.
struct Compound<'a> {
    c: &'a mut Checker,
    index: usize,
}

impl Compound<'_> {
    fn element<T: Serialize + ?Sized>(&mut self, seg: Seg, v: &T) -> Result<(), Stop> {
        self.c.path.push(seg);
        let r = v.serialize(&mut *self.c);
        self.c.path.pop();
        r
    }
    fn next_index<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Stop> {
        let i = self.index;
        self.index += 1;
        self.element(Seg::Index(i), v)
    }
}

macro_rules! ignore {
    ($($f:ident: $t:ty),*) => {
        $(fn $f(self, _: $t) -> Result<(), Stop> { Ok(()) })*
    };
}

impl<'a> ser::Serializer for &'a mut Checker {
    type Ok = ();
    type Error = Stop;
    type SerializeSeq = Compound<'a>;
    type SerializeTuple = Compound<'a>;
    type SerializeTupleStruct = Compound<'a>;
    type SerializeTupleVariant = Compound<'a>;
    type SerializeMap = Compound<'a>;
    type SerializeStruct = Compound<'a>;
    type SerializeStructVariant = Compound<'a>;

    ignore!(serialize_bool: bool, serialize_i8: i8, serialize_i16: i16, serialize_i32: i32,
        serialize_i64: i64, serialize_u8: u8, serialize_u16: u16, serialize_u32: u32,
        serialize_u64: u64, serialize_char: char, serialize_str: &str, serialize_bytes: &[u8],
        serialize_unit_struct: &'static str);

    fn serialize_f32(self, v: f32) -> Result<(), Stop> {
        self.float(v as f64)
    }
    fn serialize_f64(self, v: f64) -> Result<(), Stop> {
        self.float(v)
    }
    fn serialize_none(self) -> Result<(), Stop> {
        Ok(())
    }
    fn serialize_some<T: Serialize + ?Sized>(self, v: &T) -> Result<(), Stop> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Stop> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Stop> {
        Ok(())
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(self, _: &'static str, v: &T) -> Result<(), Stop> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        v: &T,
    ) -> Result<(), Stop> {
        Compound { c: self, index: 0 }.element(Seg::Key(variant.into()), v)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Compound<'a>, Stop> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Compound<'a>, Stop> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, Stop> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, Stop> {
        self.path.push(Seg::Key(variant.into()));
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Compound<'a>, Stop> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Compound<'a>, Stop> {
        Ok(Compound { c: self, index: 0 })
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        variant: &'static str,
        _: usize,
    ) -> Result<Compound<'a>, Stop> {
        self.path.push(Seg::Key(variant.into()));
        Ok(Compound { c: self, index: 0 })
    }
}

/// The sequence-like compounds: elements are numbered; a variant's name was pushed on entry
/// and is popped at the end.
macro_rules! indexed {
    ($($tr:ident :: $f:ident, $pops:expr;)*) => {$(
        impl ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = Stop;
            fn $f<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Stop> {
                self.next_index(v)
            }
            fn end(self) -> Result<(), Stop> {
                if $pops {
                    self.c.path.pop();
                }
                Ok(())
            }
        }
    )*};
}

indexed! {
    SerializeSeq::serialize_element, false;
    SerializeTuple::serialize_element, false;
    SerializeTupleStruct::serialize_field, false;
    SerializeTupleVariant::serialize_field, true;
}

impl ser::SerializeMap for Compound<'_> {
    type Ok = ();
    type Error = Stop;
    fn serialize_key<T: Serialize + ?Sized>(&mut self, _: &T) -> Result<(), Stop> {
        Ok(())
    }
    fn serialize_value<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Stop> {
        self.next_index(v)
    }
    fn serialize_entry<K: Serialize + ?Sized, V: Serialize + ?Sized>(
        &mut self,
        k: &K,
        v: &V,
    ) -> Result<(), Stop> {
        // String keys name the path; other keys fall back to the entry's position.
        match serde_json::to_value(k) {
            Ok(serde_json::Value::String(s)) => self.element(Seg::Key(s), v),
            _ => self.next_index(v),
        }
    }
    fn end(self) -> Result<(), Stop> {
        Ok(())
    }
}

/// The struct-like compounds: fields are named; a variant's name is popped at the end.
macro_rules! named {
    ($($tr:ident, $pops:expr;)*) => {$(
        impl ser::$tr for Compound<'_> {
            type Ok = ();
            type Error = Stop;
            fn serialize_field<T: Serialize + ?Sized>(&mut self, key: &'static str, v: &T) -> Result<(), Stop> {
                self.element(Seg::Key(key.into()), v)
            }
            fn end(self) -> Result<(), Stop> {
                if $pops {
                    self.c.path.pop();
                }
                Ok(())
            }
        }
    )*};
}

named! {
    SerializeStruct, false;
    SerializeStructVariant, true;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize)]
    struct Camera {
        k: [[f64; 3]; 3],
        dist: Vec<f64>,
        name: Option<String>,
    }

    #[derive(serde::Serialize)]
    struct File {
        intrinsics: Camera,
        lights: std::collections::BTreeMap<String, f32>,
    }

    #[test]
    fn names_the_key_of_the_first_non_finite_number() {
        let mut file = File {
            intrinsics: Camera {
                k: [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]],
                dist: vec![0.1],
                name: None,
            },
            lights: [("sun".to_string(), 3.0)].into(),
        };
        assert!(to_json_pretty(&file).unwrap().ends_with("}\n"));
        file.intrinsics.k[0][2] = f64::NAN;
        assert_eq!(check_finite(&file).unwrap_err().key, "intrinsics.k[0][2]");
        file.intrinsics.k[0][2] = 1.0;
        file.lights.insert("lamp".into(), f32::NEG_INFINITY);
        let e = to_json_pretty(&file).unwrap_err().to_string();
        assert_eq!(e, "lights.lamp: non-finite number -inf (not written)");
        assert!(check_finite(&serde_json::json!({"a": [1.0, 2.0]})).is_ok());
        assert_eq!(check_finite(&f64::INFINITY).unwrap_err().key, "(value)");
    }
}
