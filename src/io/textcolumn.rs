//! A column of text fields held as one buffer and the end of each field in it.

use std::fmt;
use std::ops::Index;

/// The fields of a text column (a log's `id`, `set`, `region`...), one after the other in one
/// buffer, with the end offset of each: a million ids are one allocation of their bytes and one
/// of their offsets (about 15 MB for ids of 7 characters), not a heap block per row (a
/// `Vec<String>` of them is about 56 MB, and its small blocks stay in the allocator's arenas
/// after they are freed). Field `i` is `column[i]` (a `&str`); [`TextColumn::iter`] gives them in
/// order.
#[derive(Clone, Default, PartialEq, Eq, Hash)]
pub struct TextColumn {
    text: String,
    ends: Vec<usize>,
}

impl TextColumn {
    /// An empty column.
    pub fn new() -> Self {
        Self::default()
    }
    /// An empty column with room for `rows` fields of `bytes` bytes in all.
    pub fn with_capacity(rows: usize, bytes: usize) -> Self {
        TextColumn {
            text: String::with_capacity(bytes),
            ends: Vec::with_capacity(rows),
        }
    }
    /// `n` copies of `field`.
    pub fn repeated(field: &str, n: usize) -> Self {
        let mut c = Self::with_capacity(n, field.len().saturating_mul(n));
        for _ in 0..n {
            c.push(field);
        }
        c
    }
    /// Number of fields.
    pub fn len(&self) -> usize {
        self.ends.len()
    }
    /// True when the column has no fields.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }
    /// Bytes of all fields together.
    pub fn text_len(&self) -> usize {
        self.text.len()
    }
    /// Room for `rows` more fields of `bytes` more bytes in all.
    pub fn reserve(&mut self, rows: usize, bytes: usize) {
        self.ends.reserve(rows);
        self.text.reserve(bytes);
    }
    /// Add a field at the end.
    pub fn push(&mut self, field: &str) {
        self.text.push_str(field);
        self.ends.push(self.text.len());
    }
    /// Field `i`, if there is one.
    pub fn get(&self, i: usize) -> Option<&str> {
        let end = *self.ends.get(i)?;
        let start = if i == 0 { 0 } else { self.ends[i - 1] };
        self.text.get(start..end)
    }
    /// The fields in order.
    pub fn iter(&self) -> Iter<'_> {
        Iter {
            column: self,
            front: 0,
            back: self.len(),
        }
    }
    /// Move every field of `other` to the end of this column, leaving `other` empty.
    pub fn append(&mut self, other: &mut TextColumn) {
        if self.is_empty() {
            std::mem::swap(self, other);
            return;
        }
        let shift = self.text.len();
        self.text.push_str(&other.text);
        self.ends.extend(other.ends.iter().map(|e| e + shift));
        other.text.clear();
        other.ends.clear();
    }
    /// The fields as owned strings.
    pub fn to_vec(&self) -> Vec<String> {
        self.iter().map(String::from).collect()
    }
}

impl Index<usize> for TextColumn {
    type Output = str;
    /// Field `i`; panics when there is none, as a slice does.
    fn index(&self, i: usize) -> &str {
        match self.get(i) {
            Some(s) => s,
            None => panic!(
                "text column index {i} out of range for {} fields",
                self.len()
            ),
        }
    }
}

impl fmt::Debug for TextColumn {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<S: AsRef<str>> FromIterator<S> for TextColumn {
    fn from_iter<I: IntoIterator<Item = S>>(iter: I) -> Self {
        let mut c = TextColumn::new();
        c.extend(iter);
        c
    }
}

impl<S: AsRef<str>> Extend<S> for TextColumn {
    fn extend<I: IntoIterator<Item = S>>(&mut self, iter: I) {
        for s in iter {
            self.push(s.as_ref());
        }
    }
}

impl<'a> IntoIterator for &'a TextColumn {
    type Item = &'a str;
    type IntoIter = Iter<'a>;
    fn into_iter(self) -> Iter<'a> {
        self.iter()
    }
}

impl<S: AsRef<str>> PartialEq<[S]> for TextColumn {
    fn eq(&self, other: &[S]) -> bool {
        self.len() == other.len() && self.iter().zip(other).all(|(a, b)| a == b.as_ref())
    }
}

impl<S: AsRef<str>, const N: usize> PartialEq<[S; N]> for TextColumn {
    fn eq(&self, other: &[S; N]) -> bool {
        *self == other[..]
    }
}

impl<S: AsRef<str>> PartialEq<Vec<S>> for TextColumn {
    fn eq(&self, other: &Vec<S>) -> bool {
        *self == other[..]
    }
}

/// The fields of a [`TextColumn`] in order.
#[derive(Debug, Clone)]
pub struct Iter<'a> {
    column: &'a TextColumn,
    front: usize,
    back: usize,
}

impl<'a> Iterator for Iter<'a> {
    type Item = &'a str;
    fn next(&mut self) -> Option<&'a str> {
        if self.front == self.back {
            return None;
        }
        self.front += 1;
        self.column.get(self.front - 1)
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.back - self.front;
        (n, Some(n))
    }
}

impl DoubleEndedIterator for Iter<'_> {
    fn next_back(&mut self) -> Option<Self::Item> {
        if self.front == self.back {
            return None;
        }
        self.back -= 1;
        self.column.get(self.back)
    }
}

impl ExactSizeIterator for Iter<'_> {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_come_back_as_pushed() {
        let mut a: TextColumn = ["p1", "", "é2"].iter().collect();
        assert_eq!(a.len(), 3);
        assert_eq!((&a[0], &a[1], &a[2]), ("p1", "", "é2"));
        assert_eq!(a.get(3), None);
        let mut b = TextColumn::repeated("x", 2);
        a.append(&mut b);
        assert!(b.is_empty());
        assert_eq!(a, ["p1", "", "é2", "x", "x"]);
        assert_eq!(a.iter().rev().collect::<Vec<_>>()[..2], ["x", "x"]);
        assert_eq!(a.iter().len(), 5);
        assert_eq!(a.to_vec(), vec!["p1", "", "é2", "x", "x"]);
        let mut empty = TextColumn::new();
        empty.append(&mut a);
        assert_eq!(empty.len(), 5);
        assert_eq!(format!("{empty:?}"), r#"["p1", "", "é2", "x", "x"]"#);
        assert_ne!(empty, ["p1"]);
    }
}
