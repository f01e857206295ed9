//! A JSON value read as its schema says: serde lets a struct be given as an array of its
//! fields in order (`"checkpoint": [null, null]`), which the scenario schema does not allow and
//! nobody means. [`Strict`] deserialises like `serde_json::Value` does, except that a struct
//! must be a JSON object, at any depth that serde reads through it. (Inside a variant of an
//! internally tagged enum serde reads from its own buffer, so a struct there, such as a fill's
//! `region`, is not held to this.)

use serde::de::{self, DeserializeSeed, IntoDeserializer, MapAccess, SeqAccess, Visitor};
use serde::forward_to_deserialize_any;
use serde_json::{Map, Value};

/// A JSON value whose structs must be objects.
pub struct Strict(pub Value);

/// The error of a [`Strict`] read (serde_json's).
type Error = serde_json::Error;

impl<'de> de::Deserializer<'de> for Strict {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_unit(),
            Value::Bool(b) => visitor.visit_bool(b),
            Value::Number(n) => {
                if let Some(u) = n.as_u64() {
                    visitor.visit_u64(u)
                } else if let Some(i) = n.as_i64() {
                    visitor.visit_i64(i)
                } else {
                    visitor.visit_f64(n.as_f64().unwrap_or(f64::NAN))
                }
            }
            Value::String(s) => visitor.visit_string(s),
            Value::Array(a) => visitor.visit_seq(Seq(a.into_iter())),
            Value::Object(o) => visitor.visit_map(Obj { iter: o.into_iter(), value: None }),
        }
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self.0 {
            Value::Null => visitor.visit_none(),
            v => visitor.visit_some(Strict(v)),
        }
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.0 {
            Value::Object(o) => visitor.visit_map(Obj { iter: o.into_iter(), value: None }),
            other => Err(de::Error::invalid_type(unexpected(&other), &"an object")),
        }
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self.0 {
            Value::String(s) => visitor.visit_enum(s.into_deserializer()),
            other => Err(de::Error::invalid_type(unexpected(&other), &"a string")),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Error> {
        visitor.visit_newtype_struct(self)
    }

    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf unit unit_struct seq tuple tuple_struct map identifier ignored_any
    }
}

fn unexpected(v: &Value) -> de::Unexpected<'_> {
    match v {
        Value::Null => de::Unexpected::Unit,
        Value::Bool(b) => de::Unexpected::Bool(*b),
        Value::Number(n) => {
            n.as_f64().map_or(de::Unexpected::Other("number"), de::Unexpected::Float)
        }
        Value::String(s) => de::Unexpected::Str(s),
        Value::Array(_) => de::Unexpected::Seq,
        Value::Object(_) => de::Unexpected::Map,
    }
}

struct Seq(std::vec::IntoIter<Value>);

impl<'de> SeqAccess<'de> for Seq {
    type Error = Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        self.0.next().map(|v| seed.deserialize(Strict(v))).transpose()
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Obj {
    iter: <Map<String, Value> as IntoIterator>::IntoIter,
    value: Option<Value>,
}

impl<'de> MapAccess<'de> for Obj {
    type Error = Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Error> {
        match self.iter.next() {
            Some((k, v)) => {
                self.value = Some(v);
                seed.deserialize(Strict(Value::String(k))).map(Some)
            }
            None => Ok(None),
        }
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, Error> {
        match self.value.take() {
            Some(v) => seed.deserialize(Strict(v)),
            None => Err(de::Error::custom("a value without its key")),
        }
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.iter.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        a: Option<u32>,
        #[serde(default)]
        b: f64,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(tag = "type", rename_all = "snake_case")]
    enum Tagged {
        One { inner: Inner },
        Two {},
    }

    #[derive(Debug, Deserialize, PartialEq)]
    #[serde(rename_all = "snake_case")]
    enum Plain {
        Bgk,
    }

    fn read<T: for<'de> Deserialize<'de>>(v: Value) -> Result<T, Error> {
        T::deserialize(Strict(v))
    }

    #[test]
    fn structs_are_objects_at_any_depth_and_the_rest_reads_as_json_does() {
        assert_eq!(
            read::<Inner>(serde_json::json!({"a": 3, "b": 2})).ok(),
            Some(Inner { a: Some(3), b: 2.0 })
        );
        assert!(read::<Inner>(serde_json::json!([3, 2.0])).is_err(), "a struct as an array");
        assert!(read::<Inner>(serde_json::json!({"a": 3, "c": 1})).is_err(), "unknown key");
        let t = read::<Tagged>(serde_json::json!({"type": "one", "inner": {"a": null}}));
        assert_eq!(t.ok(), Some(Tagged::One { inner: Inner { a: None, b: 0.0 } }));
        assert_eq!(read::<Tagged>(serde_json::json!({"type": "two"})).ok(), Some(Tagged::Two {}));
        assert_eq!(read::<Plain>(serde_json::json!("bgk")).ok(), Some(Plain::Bgk));
        assert_eq!(
            read::<Vec<[f64; 2]>>(serde_json::json!([[1, 2.5]])).ok(),
            Some(vec![[1.0, 2.5]])
        );
        assert!(read::<u32>(serde_json::json!(-1)).is_err());
        assert_eq!(
            read::<Value>(serde_json::json!({"x": [1, null]})).ok(),
            Some(serde_json::json!({"x": [1, null]}))
        );
    }
}
