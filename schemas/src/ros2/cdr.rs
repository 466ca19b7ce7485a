//! The CDR encoding of ROS 2 payloads (XCDR1, little endian, "CDR_LE"): a [`Writer`] and a
//! [`Reader`] of primitives, strings, sequences and fixed arrays.
//!
//! **Layout**: the 4-byte encapsulation header [`ENCAPSULATION_CDR_LE`] (`00 01 00 00`:
//! representation CDR little endian, options 0), then the fields in declaration order. A
//! primitive of size 2, 4 or 8 bytes starts at a multiple of its size, counted from the first
//! byte *after* the header; the gap is zero padding. A string is a `u32` length counting its
//! trailing NUL, its UTF-8 bytes, and the NUL. A sequence is a `u32` element count then its
//! elements; a fixed array (`float64[36]`) is its elements alone.
//!
//! **Reading** never panics, whatever the input: a payload shorter than the header, another
//! representation (big-endian CDR, XCDR2, ...), a truncated field, a length prefix larger than
//! what is left (refused before anything is allocated), a string without its NUL or not UTF-8,
//! and trailing bytes are each a [`CdrError`]. The header's two option bytes are not checked
//! (Cyclone DDS writes its padding count there). Up to 3 trailing zero bytes are accepted, as
//! rosbags and the DDS implementations accept the padding of a payload to a multiple of 4; more,
//! or non-zero ones, are refused.
//!
//! Every offset in a [`CdrError`] counts bytes from the start of the payload, header included, so
//! it points into a hex dump of what was received.

use thiserror::Error;

/// The encapsulation header of a little-endian XCDR1 payload: representation `00 01`, options
/// `00 00`.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Length of the encapsulation header (bytes).
pub const ENCAPSULATION_LEN: usize = 4;
/// The most trailing zero padding [`Reader::finish`] accepts (bytes).
pub const MAX_TRAILING_PADDING: usize = 3;

/// Why a CDR payload could not be read. Offsets count from the start of the payload, the
/// encapsulation header included; `what` names the field being read (`"Image.data"`).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CdrError {
    /// The payload is shorter than the 4-byte encapsulation header.
    #[error("CDR payload of {len} bytes is shorter than the 4-byte encapsulation header")]
    MissingHeader {
        /// Length of the payload (bytes).
        len: usize,
    },
    /// The representation identifier is not `00 01` (CDR little endian).
    #[error(
        "unsupported CDR encapsulation {:02x} {:02x} (only 00 01, CDR little endian, is read){}",
        found[0],
        found[1],
        representation_hint(*found)
    )]
    UnsupportedEncapsulation {
        /// The first two bytes of the payload.
        found: [u8; 2],
    },
    /// The payload ends inside a field.
    #[error(
        "CDR payload truncated reading {what} at offset {offset}: needs {needed} bytes, {available} left"
    )]
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Where the field starts (after its alignment padding, bytes).
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Bytes left in the payload from `offset`.
        available: usize,
    },
    /// A string length or sequence count asks for more than the payload has left.
    #[error(
        "{what} at offset {offset} claims {count} elements of at least {min_element_bytes} bytes each, but only {available} bytes are left"
    )]
    LengthTooLarge {
        /// The string or sequence being read.
        what: &'static str,
        /// Where its `u32` length prefix starts (bytes).
        offset: usize,
        /// The length read.
        count: u32,
        /// The fewest bytes one element takes.
        min_element_bytes: usize,
        /// Bytes left after the length prefix.
        available: usize,
    },
    /// A string's length is 0 (it must count the NUL) or its last byte is not NUL.
    #[error("string {what} at offset {offset} does not end with NUL")]
    StringWithoutNul {
        /// The string being read.
        what: &'static str,
        /// Where its `u32` length prefix starts (bytes).
        offset: usize,
    },
    /// A string's bytes are not UTF-8.
    #[error("string {what} at offset {offset} is not UTF-8: {source}")]
    StringNotUtf8 {
        /// The string being read.
        what: &'static str,
        /// Where its `u32` length prefix starts (bytes).
        offset: usize,
        /// Where the UTF-8 decoding failed.
        source: std::str::Utf8Error,
    },
    /// More than 3 bytes, or a non-zero byte, follow the message.
    #[error(
        "{count} bytes left after the message at offset {offset} (at most {MAX_TRAILING_PADDING} zero padding bytes are allowed)"
    )]
    TrailingBytes {
        /// Where the message ended (bytes).
        offset: usize,
        /// How many bytes follow it.
        count: usize,
    },
}

/// Names the representations one may meet instead of CDR little endian.
fn representation_hint(found: [u8; 2]) -> &'static str {
    match found {
        [0x00, 0x00] => ": CDR big endian",
        [0x00, 0x02] | [0x00, 0x03] => ": PL_CDR (parameter list)",
        [0x00, 0x06] | [0x00, 0x07] => ": XCDR2 plain",
        [0x00, 0x08] | [0x00, 0x09] => ": XCDR2 delimited",
        [0x00, 0x0a] | [0x00, 0x0b] => ": XCDR2 parameter list",
        _ => "",
    }
}

/// Writes a little-endian CDR payload, the encapsulation header first.
#[derive(Debug, Clone)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Self::new()
    }
}

impl Writer {
    /// A payload holding only the encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(0)
    }

    /// As [`Writer::new`], with room for `body_bytes` bytes after the header.
    pub fn with_capacity(body_bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(ENCAPSULATION_LEN.saturating_add(body_bytes));
        buf.extend_from_slice(&ENCAPSULATION_CDR_LE);
        Self { buf }
    }

    /// Zero padding up to a multiple of `alignment` bytes after the header.
    fn align(&mut self, alignment: usize) {
        let body = self.buf.len() - ENCAPSULATION_LEN;
        let pad = (alignment - body % alignment) % alignment;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// `bytes`, aligned to their own size (CDR aligns each primitive so).
    fn put_aligned<const N: usize>(&mut self, bytes: [u8; N]) {
        self.align(N);
        self.buf.extend_from_slice(&bytes);
    }

    /// A `u8` (`uint8`, `byte`, `char`).
    pub fn write_u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`: one byte, 0 or 1.
    pub fn write_bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `u16`, aligned to 2.
    pub fn write_u16(&mut self, v: u16) {
        self.put_aligned(v.to_le_bytes());
    }

    /// An `i32`, aligned to 4.
    pub fn write_i32(&mut self, v: i32) {
        self.put_aligned(v.to_le_bytes());
    }

    /// A `u32`, aligned to 4.
    pub fn write_u32(&mut self, v: u32) {
        self.put_aligned(v.to_le_bytes());
    }

    /// An `f32`, aligned to 4.
    pub fn write_f32(&mut self, v: f32) {
        self.put_aligned(v.to_le_bytes());
    }

    /// An `i64`, aligned to 8.
    pub fn write_i64(&mut self, v: i64) {
        self.put_aligned(v.to_le_bytes());
    }

    /// A `u64`, aligned to 8.
    pub fn write_u64(&mut self, v: u64) {
        self.put_aligned(v.to_le_bytes());
    }

    /// An `f64`, aligned to 8.
    pub fn write_f64(&mut self, v: f64) {
        self.put_aligned(v.to_le_bytes());
    }

    /// A length prefix or sequence count.
    ///
    /// # Panics
    /// If `len` exceeds `u32::MAX`, which CDR cannot carry (a sequence of over 4 Gi elements).
    pub fn write_len(&mut self, len: usize) {
        let len = u32::try_from(len)
            .unwrap_or_else(|_| panic!("CDR length {len} does not fit the u32 length prefix"));
        self.write_u32(len);
    }

    /// A string: its `u32` length counting the NUL, its bytes, the NUL.
    ///
    /// # Panics
    /// If the string is 4 GiB or longer.
    pub fn write_string(&mut self, s: &str) {
        self.write_len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A fixed array of `f64` (`float64[N]`): the elements alone, no count.
    pub fn write_f64_array(&mut self, values: &[f64]) {
        if values.is_empty() {
            return;
        }
        self.align(8);
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// A `uint8[]` sequence: its `u32` count and the bytes.
    ///
    /// # Panics
    /// If `bytes` holds 4 GiB or more.
    pub fn write_u8_sequence(&mut self, bytes: &[u8]) {
        self.write_len(bytes.len());
        self.buf.extend_from_slice(bytes);
    }

    /// The payload, header included, without trailing padding.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads a little-endian CDR payload field by field; see the module doc for what it refuses.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    /// The bytes after the encapsulation header.
    body: &'a [u8],
    /// Next byte to read, counted in `body`.
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Checks the encapsulation header and starts after it.
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let Some((&[r0, r1, _options0, _options1], body)) =
            payload.split_first_chunk::<ENCAPSULATION_LEN>()
        else {
            return Err(CdrError::MissingHeader { len: payload.len() });
        };
        let [le0, le1, _, _] = ENCAPSULATION_CDR_LE;
        if [r0, r1] != [le0, le1] {
            return Err(CdrError::UnsupportedEncapsulation { found: [r0, r1] });
        }
        Ok(Self { body, pos: 0 })
    }

    /// Offset of the next byte to read, counted from the start of the payload (bytes).
    pub fn offset(&self) -> usize {
        self.pos + ENCAPSULATION_LEN
    }

    /// Bytes left to read.
    pub fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.pos)
    }

    /// Skips the padding up to a multiple of `alignment` after the header. Padding past the end
    /// is left for the next read to report.
    fn align(&mut self, alignment: usize) {
        let pad = (alignment - self.pos % alignment) % alignment;
        self.pos = self.pos.saturating_add(pad);
    }

    /// The next `n` bytes, unaligned.
    fn take(&mut self, what: &'static str, n: usize) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n);
        match end.and_then(|end| self.body.get(self.pos..end)) {
            Some(bytes) => {
                self.pos += n;
                Ok(bytes)
            }
            None => Err(CdrError::Truncated {
                what,
                offset: self.offset(),
                needed: n,
                available: self.remaining(),
            }),
        }
    }

    /// The next `N` bytes after aligning to `N`.
    fn take_aligned<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N);
        let bytes = self.take(what, N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// A `u8`.
    pub fn read_u8(&mut self, what: &'static str) -> Result<u8, CdrError> {
        self.take_aligned(what).map(u8::from_le_bytes)
    }

    /// A `u16`.
    pub fn read_u16(&mut self, what: &'static str) -> Result<u16, CdrError> {
        self.take_aligned(what).map(u16::from_le_bytes)
    }

    /// An `i32`.
    pub fn read_i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        self.take_aligned(what).map(i32::from_le_bytes)
    }

    /// A `u32`.
    pub fn read_u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        self.take_aligned(what).map(u32::from_le_bytes)
    }

    /// An `f32`.
    pub fn read_f32(&mut self, what: &'static str) -> Result<f32, CdrError> {
        self.take_aligned(what).map(f32::from_le_bytes)
    }

    /// An `i64`.
    pub fn read_i64(&mut self, what: &'static str) -> Result<i64, CdrError> {
        self.take_aligned(what).map(i64::from_le_bytes)
    }

    /// A `u64`.
    pub fn read_u64(&mut self, what: &'static str) -> Result<u64, CdrError> {
        self.take_aligned(what).map(u64::from_le_bytes)
    }

    /// An `f64`.
    pub fn read_f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        self.take_aligned(what).map(f64::from_le_bytes)
    }

    /// A sequence count or string length, refused if `count × min_element_bytes` exceeds what is
    /// left, so that a caller may allocate `count` elements. `min_element_bytes` is the fewest
    /// bytes one element can take (at least 1 is assumed).
    pub fn read_len(
        &mut self,
        what: &'static str,
        min_element_bytes: usize,
    ) -> Result<usize, CdrError> {
        self.align(4);
        let offset = self.offset();
        let count = self.read_u32(what)?;
        let min_element_bytes = min_element_bytes.max(1);
        let available = self.remaining();
        let fits = usize::try_from(count)
            .ok()
            .and_then(|n| n.checked_mul(min_element_bytes))
            .is_some_and(|need| need <= available);
        match usize::try_from(count) {
            Ok(n) if fits => Ok(n),
            _ => Err(CdrError::LengthTooLarge {
                what,
                offset,
                count,
                min_element_bytes,
                available,
            }),
        }
    }

    /// A string: `u32` length counting the NUL, UTF-8 bytes, NUL.
    pub fn read_string(&mut self, what: &'static str) -> Result<String, CdrError> {
        self.align(4);
        let offset = self.offset();
        let len = self.read_len(what, 1)?;
        let bytes = self.take(what, len)?;
        let Some((&0, text)) = bytes.split_last() else {
            return Err(CdrError::StringWithoutNul { what, offset });
        };
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(source) => Err(CdrError::StringNotUtf8 {
                what,
                offset,
                source,
            }),
        }
    }

    /// A fixed array of `N` `f64` (`float64[N]`): no count.
    pub fn read_f64_array<const N: usize>(
        &mut self,
        what: &'static str,
    ) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.read_f64(what)?;
        }
        Ok(out)
    }

    /// A `uint8[]` sequence: `u32` count, the bytes.
    pub fn read_u8_sequence(&mut self, what: &'static str) -> Result<Vec<u8>, CdrError> {
        let len = self.read_len(what, 1)?;
        self.take(what, len).map(<[u8]>::to_vec)
    }

    /// A sequence of messages: the count (checked against `min_element_bytes`, the fewest bytes
    /// one element can take), then `read_element` for each.
    pub fn read_sequence<T>(
        &mut self,
        what: &'static str,
        min_element_bytes: usize,
        mut read_element: impl FnMut(&mut Self) -> Result<T, CdrError>,
    ) -> Result<Vec<T>, CdrError> {
        let len = self.read_len(what, min_element_bytes)?;
        let mut out = Vec::with_capacity(len);
        for _ in 0..len {
            out.push(read_element(self)?);
        }
        Ok(out)
    }

    /// Ends the read: accepts at most [`MAX_TRAILING_PADDING`] trailing bytes, all zero.
    pub fn finish(self) -> Result<(), CdrError> {
        let rest = self.body.get(self.pos..).unwrap_or_default();
        if rest.len() > MAX_TRAILING_PADDING || rest.iter().any(|&b| b != 0) {
            return Err(CdrError::TrailingBytes {
                offset: self.offset(),
                count: rest.len(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = Writer::new();
        w.write_u8(7);
        w.write_f64(1.0);
        w.write_u16(3);
        w.write_u32(9);
        let bytes = w.finish();
        assert_eq!(&bytes[..4], &ENCAPSULATION_CDR_LE);
        // u8 at 0, f64 at 8, u16 at 16, u32 at 20: 24 body bytes.
        assert_eq!(bytes.len(), 4 + 24);
        assert_eq!(&bytes[4..12], &[7, 0, 0, 0, 0, 0, 0, 0]);
        let mut r = Reader::new(&bytes).unwrap();
        assert_eq!(r.read_u8("a").unwrap(), 7);
        assert_eq!(r.read_f64("b").unwrap(), 1.0);
        assert_eq!(r.read_u16("c").unwrap(), 3);
        assert_eq!(r.read_u32("d").unwrap(), 9);
        r.finish().unwrap();
    }

    #[test]
    fn string_layout() {
        let mut w = Writer::new();
        w.write_string("ab");
        assert_eq!(w.finish(), [0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
    }

    #[test]
    fn strings_refused() {
        // Length 0: no room for the NUL.
        let r = Reader::new(&[0, 1, 0, 0, 0, 0, 0, 0])
            .unwrap()
            .read_string("s");
        assert_eq!(
            r,
            Err(CdrError::StringWithoutNul {
                what: "s",
                offset: 4
            })
        );
        // Last byte not NUL.
        let r = Reader::new(&[0, 1, 0, 0, 2, 0, 0, 0, b'a', b'b'])
            .unwrap()
            .read_string("s");
        assert_eq!(
            r,
            Err(CdrError::StringWithoutNul {
                what: "s",
                offset: 4
            })
        );
        // Not UTF-8.
        let r = Reader::new(&[0, 1, 0, 0, 2, 0, 0, 0, 0xff, 0])
            .unwrap()
            .read_string("s");
        assert!(matches!(
            r,
            Err(CdrError::StringNotUtf8 {
                what: "s",
                offset: 4,
                ..
            })
        ));
        // Length past the end.
        let r = Reader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 0])
            .unwrap()
            .read_string("s");
        assert!(matches!(
            r,
            Err(CdrError::LengthTooLarge {
                count: u32::MAX,
                ..
            })
        ));
    }

    #[test]
    fn headers_refused() {
        assert_eq!(
            Reader::new(&[0, 1, 0]).err(),
            Some(CdrError::MissingHeader { len: 3 })
        );
        let err = Reader::new(&[0, 0, 0, 0]).err().unwrap();
        assert_eq!(err, CdrError::UnsupportedEncapsulation { found: [0, 0] });
        assert!(err.to_string().contains("big endian"), "{err}");
        // The option bytes are not checked.
        assert!(Reader::new(&[0, 1, 0, 3]).is_ok());
    }

    #[test]
    fn trailing_bytes() {
        let ok = Reader::new(&[0, 1, 0, 0, 0, 0, 0]).unwrap();
        ok.finish().unwrap();
        let four = Reader::new(&[0, 1, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(
            four.finish(),
            Err(CdrError::TrailingBytes {
                offset: 4,
                count: 4
            })
        );
        let nonzero = Reader::new(&[0, 1, 0, 0, 1]).unwrap();
        assert_eq!(
            nonzero.finish(),
            Err(CdrError::TrailingBytes {
                offset: 4,
                count: 1
            })
        );
    }

    #[test]
    fn truncation_reports_the_field() {
        let mut r = Reader::new(&[0, 1, 0, 0, 1, 0, 0, 0, 0, 0]).unwrap();
        r.read_u32("n").unwrap();
        let err = r.read_f64("x").unwrap_err();
        assert_eq!(
            err,
            CdrError::Truncated {
                what: "x",
                offset: 12,
                needed: 8,
                available: 0
            }
        );
    }

    #[test]
    fn huge_sequence_refused_before_allocating() {
        let mut r = Reader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f, 1, 2, 3]).unwrap();
        let err = r.read_sequence("v", 69, |r| r.read_u8("e")).unwrap_err();
        assert!(matches!(
            err,
            CdrError::LengthTooLarge {
                count: 0x7fff_ffff,
                available: 3,
                ..
            }
        ));
    }
}
