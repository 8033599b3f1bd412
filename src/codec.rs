//! The byte codec of the binary state files: the engine restart (`dem::Checkpoint`), the
//! sampler's sums (`measure::Sampler::to_bytes`) and the run checkpoints (`study::checkpoint`).
//!
//! Little endian throughout: a `u64` as 8 bytes, an `f64` by its bit pattern as a `u64` (so every
//! value, NaN payloads and signed zeros included, round-trips exactly), a `u32` as 4 bytes. A
//! sequence is its length as a `u64` followed by its items; [`Writer::raw`] writes bytes without
//! a length (a magic). The layout of each file (which fields, in which order) belongs to its
//! owner; this module only fixes how one field is written.
//!
//! The reader is bounds-checked and never panics: every read fails on truncated data, and a
//! length is checked against the bytes left before anything is allocated, so a corrupt length
//! cannot make a reader allocate more than the input's size.
//!
//! A leaf of the crate: it imports nothing of it, so every layer (the engine included) may use it.
//! It is in the simulation stage's fingerprint sets (`build.rs`): the engine's restart is read
//! through it when a continuation starts from its parent's end state.

/// Why bytes do not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    #[error("truncated: {need} bytes needed at offset {at}, {left} left")]
    Truncated { at: usize, need: usize, left: usize },
    #[error("a count of {count} items of {item} bytes exceeds the {left} bytes left")]
    Count {
        count: u64,
        item: usize,
        left: usize,
    },
    #[error("flag {0} is not 0 or 1")]
    Flag(u64),
    #[error("{0} bytes of trailing data")]
    Trailing(usize),
}

impl From<CodecError> for String {
    fn from(e: CodecError) -> String {
        e.to_string()
    }
}

/// Appends fields to a byte buffer.
#[derive(Debug, Default, Clone)]
pub struct Writer(Vec<u8>);

impl Writer {
    pub fn new() -> Self {
        Self::default()
    }
    /// Bytes as they are, without a length (a magic, a checksum).
    pub fn raw(&mut self, b: &[u8]) {
        self.0.extend_from_slice(b);
    }
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// An `f64` by its bit pattern.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    /// A flag as the `u64` 0 or 1 ([`Reader::flag`]).
    pub fn flag(&mut self, v: bool) {
        self.u64(v as u64);
    }
    /// Length, then the bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.raw(b);
    }
    /// Length, then each value by its bit pattern.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.f64(x);
        }
    }
    /// Length (as a `u64`), then each value as 4 bytes.
    pub fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    /// The bytes written so far.
    pub fn as_bytes(&self) -> &[u8] {
        &self.0
    }
    pub fn into_bytes(self) -> Vec<u8> {
        self.0
    }
}

/// Reads fields from a byte slice, in the order they were written.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    d: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub fn new(d: &'a [u8]) -> Self {
        Reader { d, pos: 0 }
    }
    /// Bytes not read yet.
    pub fn left(&self) -> usize {
        self.d.len() - self.pos
    }
    /// The next `n` bytes as they are.
    pub fn raw(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        if n > self.left() {
            return Err(CodecError::Truncated {
                at: self.pos,
                need: n,
                left: self.left(),
            });
        }
        let s = &self.d[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    pub fn u64(&mut self) -> Result<u64, CodecError> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.raw(8)?);
        Ok(u64::from_le_bytes(a))
    }
    pub fn f64(&mut self) -> Result<f64, CodecError> {
        self.u64().map(f64::from_bits)
    }
    /// A `u64` that must be 0 or 1.
    pub fn flag(&mut self) -> Result<bool, CodecError> {
        match self.u64()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(CodecError::Flag(v)),
        }
    }
    /// A count of items that take at least `item` bytes each, checked against the bytes left.
    pub fn count(&mut self, item: usize) -> Result<usize, CodecError> {
        let count = self.u64()?;
        let left = self.left();
        if count > (left / item.max(1)) as u64 {
            return Err(CodecError::Count { count, item, left });
        }
        Ok(count as usize)
    }
    /// A length, then that many bytes ([`Writer::bytes`]).
    pub fn bytes(&mut self) -> Result<&'a [u8], CodecError> {
        let n = self.count(1)?;
        self.raw(n)
    }
    /// [`Writer::f64s`].
    pub fn f64s(&mut self) -> Result<Vec<f64>, CodecError> {
        let n = self.count(8)?;
        let b = self.raw(8 * n)?;
        Ok(b.chunks_exact(8)
            .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().expect("8 bytes"))))
            .collect())
    }
    /// [`Writer::u32s`].
    pub fn u32s(&mut self) -> Result<Vec<u32>, CodecError> {
        let n = self.count(4)?;
        let b = self.raw(4 * n)?;
        Ok(b.chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    /// Every byte was read.
    pub fn finish(&self) -> Result<(), CodecError> {
        match self.left() {
            0 => Ok(()),
            n => Err(CodecError::Trailing(n)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_round_trips_in_the_documented_layout() {
        let mut w = Writer::new();
        w.raw(b"M\0");
        w.u64(7);
        w.f64(-0.0);
        w.f64(f64::from_bits(0x7ff8_0000_dead_beef));
        w.flag(true);
        w.bytes(b"abc");
        w.f64s(&[1.5, -2.0]);
        w.u32s(&[3, u32::MAX]);
        let b = w.into_bytes();
        // Little endian, lengths as u64.
        assert_eq!(&b[..2], b"M\0");
        assert_eq!(&b[2..10], &7u64.to_le_bytes());
        assert_eq!(&b[34..42], &3u64.to_le_bytes());
        assert_eq!(b.len(), 2 + 8 * 4 + (8 + 3) + (8 + 16) + (8 + 8));
        let mut r = Reader::new(&b);
        assert_eq!(r.raw(2).unwrap(), b"M\0");
        assert_eq!(r.u64().unwrap(), 7);
        assert_eq!(r.f64().unwrap().to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.f64().unwrap().to_bits(), 0x7ff8_0000_dead_beef);
        assert!(r.flag().unwrap());
        assert_eq!(r.bytes().unwrap(), b"abc");
        assert_eq!(r.f64s().unwrap(), [1.5, -2.0]);
        assert_eq!(r.u32s().unwrap(), [3, u32::MAX]);
        assert_eq!(r.finish(), Ok(()));
    }

    #[test]
    fn bad_data_is_an_error_never_a_panic_or_a_huge_allocation() {
        // A length of 2⁶⁴ − 1 with 8 bytes left.
        let mut w = Writer::new();
        w.u64(u64::MAX);
        w.u64(0);
        let b = w.into_bytes();
        let mut r = Reader::new(&b);
        assert!(matches!(r.f64s(), Err(CodecError::Count { .. })));
        let mut r = Reader::new(&b);
        assert!(matches!(r.u32s(), Err(CodecError::Count { .. })));
        let mut r = Reader::new(&b);
        assert!(matches!(r.bytes(), Err(CodecError::Count { .. })));
        let mut r = Reader::new(&b[..5]);
        assert!(matches!(
            r.u64(),
            Err(CodecError::Truncated { need: 8, .. })
        ));
        let mut r = Reader::new(&b);
        assert_eq!(r.flag(), Err(CodecError::Flag(u64::MAX)));
        assert_eq!(r.finish(), Err(CodecError::Trailing(8)));
        assert!(matches!(
            Reader::new(&b).raw(usize::MAX),
            Err(CodecError::Truncated { .. })
        ));
    }
}
