//! The blackboard: named values shared by the nodes of one tree.
//!
//! Keys used by the mission are turned into slots when the tree is built, so a port read is
//! an index, not a string lookup. Keys starting with `@` are private to one subtree instance
//! (literal subtree port values) and are left out of [`Blackboard::iter`].

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::value::Value;

/// Index of a key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Slot(pub(crate) u32);

#[derive(Clone, Debug, Default)]
pub struct Blackboard {
    index: BTreeMap<Arc<str>, Slot>,
    names: Vec<Arc<str>>,
    values: Vec<Option<Value>>,
}

impl Blackboard {
    pub fn new() -> Self {
        Self::default()
    }

    /// The slot of `key`, created (without a value) if new.
    pub fn slot(&mut self, key: &str) -> Slot {
        if let Some(s) = self.index.get(key) {
            return *s;
        }
        let s = Slot(self.names.len() as u32);
        let name: Arc<str> = Arc::from(key);
        self.index.insert(name.clone(), s);
        self.names.push(name);
        self.values.push(None);
        s
    }

    /// The slot of `key` if the key exists.
    pub fn find(&self, key: &str) -> Option<Slot> {
        self.index.get(key).copied()
    }

    /// The key of a slot.
    pub fn key_of(&self, slot: Slot) -> Option<&str> {
        self.names.get(slot.0 as usize).map(|n| &**n)
    }

    pub fn get(&self, key: &str) -> Option<&Value> {
        self.find(key).and_then(|s| self.get_slot(s))
    }

    pub fn get_slot(&self, slot: Slot) -> Option<&Value> {
        self.values.get(slot.0 as usize).and_then(Option::as_ref)
    }

    /// Sets `key` (creating it).
    pub fn set(&mut self, key: &str, v: impl Into<Value>) {
        let s = self.slot(key);
        self.set_slot(s, v.into());
    }

    pub fn set_slot(&mut self, slot: Slot, v: Value) {
        if let Some(cell) = self.values.get_mut(slot.0 as usize) {
            *cell = Some(v);
        }
    }

    /// Removes the value of `key` (the key stays known).
    pub fn unset(&mut self, key: &str) {
        if let Some(s) = self.find(key) {
            if let Some(cell) = self.values.get_mut(s.0 as usize) {
                *cell = None;
            }
        }
    }

    /// Keys with a value, in key order, without private (`@`) keys.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.index.iter().filter_map(|(k, s)| {
            if k.starts_with('@') {
                return None;
            }
            self.get_slot(*s).map(|v| (&**k, v))
        })
    }

    /// Every known key (also those without a value), in key order, without private keys.
    pub fn keys(&self) -> impl Iterator<Item = &str> {
        self.index
            .keys()
            .map(|k| &**k)
            .filter(|k| !k.starts_with('@'))
    }

    /// A copy of the public values.
    pub fn snapshot(&self) -> BTreeMap<String, Value> {
        self.iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_names_and_private_keys() {
        let mut bb = Blackboard::new();
        let a = bb.slot("a");
        assert_eq!(bb.slot("a"), a);
        assert_eq!(bb.get("a"), None);
        bb.set("b", 2.0);
        bb.set_slot(a, Value::Int(1));
        bb.set("@sub.x", true);
        let keys: Vec<_> = bb.iter().map(|(k, _)| k).collect();
        assert_eq!(keys, ["a", "b"]);
        assert_eq!(bb.get("@sub.x"), Some(&Value::Bool(true)));
        bb.unset("a");
        assert_eq!(bb.get("a"), None);
        assert_eq!(bb.keys().collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(bb.key_of(a), Some("a"));
    }
}
