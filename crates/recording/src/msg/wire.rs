//! The two wire formats of ROS messages behind one reading trait, so each message decoder is
//! written once.
//!
//! ROS1 serialization is packed little endian with `u32`-length strings, `time` as
//! `u32 sec + u32 nsec` and a `seq` first in `std_msgs/Header`. CDR (ROS2) starts with a 4-byte
//! encapsulation header, aligns every primitive to its size relative to the byte after that
//! header, counts the NUL in string lengths, stores `builtin_interfaces/Time` as
//! `i32 sec + u32 nanosec` and has no `seq`.

use roadtruth_types::{Header, Stamp};

use crate::limits::{MAX_ARRAY_ELEMENTS, MAX_STRING_BYTES};
use crate::msg::DecodeError;

type Result<T> = std::result::Result<T, DecodeError>;

/// Reads the fields of one serialized message in order. Every read checks bounds and caps;
/// borrowed results point into the payload.
pub trait Wire<'a> {
    /// Offset of the next byte inside the whole payload.
    fn offset(&self) -> usize;
    /// Bytes left after the cursor.
    fn remaining(&self) -> usize;
    /// Skips padding so the next field of `size` bytes is aligned (CDR only).
    fn align(&mut self, size: usize, field: &'static str) -> Result<()>;
    /// `len` raw bytes, borrowed (no alignment: a `uint8[]` body).
    fn bytes(&mut self, field: &'static str, len: usize) -> Result<&'a [u8]>;
    /// True when multi-byte primitives are big endian.
    fn big_endian(&self) -> bool;
    /// A string, borrowed (invalid UTF-8 is an error: frame ids and encodings are ASCII).
    fn string(&mut self, field: &'static str) -> Result<&'a str>;
    /// A `time` / `builtin_interfaces/Time`.
    fn time(&mut self, field: &'static str) -> Result<Stamp>;
    /// A `std_msgs/Header`.
    fn header(&mut self) -> Result<Header>;

    /// Reads `N` bytes of one primitive, aligned to `N`.
    fn primitive<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N]> {
        self.align(N, field)?;
        let b = self.bytes(field, N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        if self.big_endian() {
            out.reverse();
        }
        // `out` now holds little-endian bytes whatever the wire order was.
        Ok(out)
    }

    /// One `uint8`.
    fn u8(&mut self, field: &'static str) -> Result<u8> {
        Ok(self.primitive::<1>(field)?[0])
    }
    /// One `int8`.
    fn i8(&mut self, field: &'static str) -> Result<i8> {
        Ok(i8::from_le_bytes(self.primitive::<1>(field)?))
    }
    /// One `bool` (any non-zero byte is true).
    fn bool(&mut self, field: &'static str) -> Result<bool> {
        Ok(self.u8(field)? != 0)
    }
    /// One `uint16`.
    fn u16(&mut self, field: &'static str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.primitive::<2>(field)?))
    }
    /// One `uint32`.
    fn u32(&mut self, field: &'static str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.primitive::<4>(field)?))
    }
    /// One `int32`.
    fn i32(&mut self, field: &'static str) -> Result<i32> {
        Ok(i32::from_le_bytes(self.primitive::<4>(field)?))
    }
    /// One `float32`.
    fn f32(&mut self, field: &'static str) -> Result<f32> {
        Ok(f32::from_le_bytes(self.primitive::<4>(field)?))
    }
    /// One `float64`.
    fn f64(&mut self, field: &'static str) -> Result<f64> {
        Ok(f64::from_le_bytes(self.primitive::<8>(field)?))
    }

    /// A fixed-size `float64[N]` (no count on either wire).
    fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    /// The element count of a sequence whose elements take at least `elem_size` bytes each;
    /// refused before anything is allocated when over [`MAX_ARRAY_ELEMENTS`] or more than the
    /// bytes left could hold.
    fn seq_len(&mut self, field: &'static str, elem_size: usize) -> Result<usize> {
        let offset = self.offset();
        let count = self.u32(field)?;
        let declared = u64::from(count);
        if declared > MAX_ARRAY_ELEMENTS {
            return Err(DecodeError::TooLarge {
                field,
                offset,
                declared,
                limit: MAX_ARRAY_ELEMENTS,
            });
        }
        let count = count as usize;
        let needed = count.saturating_mul(elem_size.max(1));
        if elem_size > 0 && needed > self.remaining() {
            return Err(DecodeError::Truncated {
                field,
                offset: self.offset(),
                needed,
                available: self.remaining(),
            });
        }
        Ok(count)
    }

    /// A `uint8[]` sequence, borrowed.
    fn byte_seq(&mut self, field: &'static str) -> Result<&'a [u8]> {
        let len = self.seq_len(field, 1)?;
        self.bytes(field, len)
    }

    /// A `float64[]` sequence.
    fn f64_seq(&mut self, field: &'static str) -> Result<Vec<f64>> {
        let len = self.seq_len(field, 8)?;
        (0..len).map(|_| self.f64(field)).collect()
    }
}

/// The byte cursor both wire formats share.
#[derive(Debug, Clone)]
struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where this cursor's bytes start inside the whole payload (for error offsets).
    base: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, field: &'static str, len: usize) -> Result<&'a [u8]> {
        let available = self.buf.len() - self.pos;
        if len > available {
            return Err(DecodeError::Truncated {
                field,
                offset: self.base + self.pos,
                needed: len,
                available,
            });
        }
        let out = &self.buf[self.pos..self.pos + len];
        self.pos += len;
        Ok(out)
    }

    fn string_len(&mut self, field: &'static str, big_endian: bool) -> Result<usize> {
        let offset = self.base + self.pos;
        let raw: [u8; 4] = self
            .take(field, 4)?
            .try_into()
            .expect("take returned exactly 4 bytes");
        let len = if big_endian {
            u32::from_be_bytes(raw)
        } else {
            u32::from_le_bytes(raw)
        };
        if u64::from(len) > MAX_STRING_BYTES {
            return Err(DecodeError::TooLarge {
                field,
                offset,
                declared: u64::from(len),
                limit: MAX_STRING_BYTES,
            });
        }
        Ok(len as usize)
    }
}

fn utf8<'a>(field: &'static str, b: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(b).map_err(|e| DecodeError::Invalid {
        field,
        what: format!("not UTF-8 ({e})"),
    })
}

/// ROS1 serialization over a payload.
#[derive(Debug, Clone)]
pub struct Ros1<'a>(Cursor<'a>);

impl<'a> Ros1<'a> {
    /// A reader at the start of `payload`.
    #[must_use]
    pub fn new(payload: &'a [u8]) -> Self {
        Self(Cursor {
            buf: payload,
            pos: 0,
            base: 0,
        })
    }
}

impl<'a> Wire<'a> for Ros1<'a> {
    fn offset(&self) -> usize {
        self.0.pos
    }
    fn remaining(&self) -> usize {
        self.0.buf.len() - self.0.pos
    }
    fn align(&mut self, _size: usize, _field: &'static str) -> Result<()> {
        Ok(())
    }
    fn bytes(&mut self, field: &'static str, len: usize) -> Result<&'a [u8]> {
        self.0.take(field, len)
    }
    fn big_endian(&self) -> bool {
        false
    }
    fn string(&mut self, field: &'static str) -> Result<&'a str> {
        let len = self.0.string_len(field, false)?;
        utf8(field, self.0.take(field, len)?)
    }
    fn time(&mut self, field: &'static str) -> Result<Stamp> {
        let sec = self.u32(field)?;
        let nsec = self.u32(field)?;
        Ok(Stamp::from_sec_nsec(i64::from(sec), nsec))
    }
    fn header(&mut self) -> Result<Header> {
        let _seq = self.u32("header.seq")?;
        let stamp = self.time("header.stamp")?;
        let frame_id = self.string("header.frame_id")?.to_owned();
        Ok(Header { stamp, frame_id })
    }
}

/// CDR (plain, either byte order) over a payload that starts with its encapsulation header.
#[derive(Debug, Clone)]
pub struct Cdr<'a> {
    cur: Cursor<'a>,
    big_endian: bool,
}

impl<'a> Cdr<'a> {
    /// Reads the 4-byte encapsulation header; refuses parameter-list and unknown kinds.
    pub fn new(payload: &'a [u8]) -> Result<Self> {
        let Some(head) = payload.get(..4) else {
            return Err(DecodeError::Truncated {
                field: "CDR encapsulation header",
                offset: 0,
                needed: 4,
                available: payload.len(),
            });
        };
        let big_endian = match (head[0], head[1]) {
            (0, 0) => true,
            (0, 1) => false,
            (0, 2 | 3) => {
                return Err(DecodeError::Invalid {
                    field: "CDR encapsulation header",
                    what: format!(
                        "parameter-list CDR (PL_CDR, kind 0x{:02x}{:02x}) is not supported, only plain CDR",
                        head[0], head[1]
                    ),
                });
            }
            (a, b) => {
                return Err(DecodeError::Invalid {
                    field: "CDR encapsulation header",
                    what: format!(
                        "unknown encapsulation kind 0x{a:02x}{b:02x} (expected 0x0000 CDR_BE or 0x0001 CDR_LE)"
                    ),
                });
            }
        };
        Ok(Self {
            cur: Cursor {
                buf: &payload[4..],
                pos: 0,
                base: 4,
            },
            big_endian,
        })
    }
}

impl<'a> Wire<'a> for Cdr<'a> {
    fn offset(&self) -> usize {
        self.cur.base + self.cur.pos
    }
    fn remaining(&self) -> usize {
        self.cur.buf.len() - self.cur.pos
    }
    fn align(&mut self, size: usize, field: &'static str) -> Result<()> {
        let pad = self.cur.pos.next_multiple_of(size) - self.cur.pos;
        if pad > 0 {
            // Padding at the very end of a payload is often left off by writers; only a
            // field that follows needs it, and that field's own read reports the truncation.
            let pad = pad.min(self.remaining());
            self.cur.take(field, pad)?;
        }
        Ok(())
    }
    fn bytes(&mut self, field: &'static str, len: usize) -> Result<&'a [u8]> {
        self.cur.take(field, len)
    }
    fn big_endian(&self) -> bool {
        self.big_endian
    }
    fn string(&mut self, field: &'static str) -> Result<&'a str> {
        self.align(4, field)?;
        let len = self.cur.string_len(field, self.big_endian)?;
        let raw = self.cur.take(field, len)?;
        // The length counts the NUL terminator; a zero length (seen from some writers) is "".
        let text = match raw.split_last() {
            Some((0, text)) => text,
            Some(_) => {
                return Err(DecodeError::Invalid {
                    field,
                    what: format!(
                        "CDR string of {len} bytes at payload offset {} lacks its NUL terminator",
                        self.offset() - len
                    ),
                });
            }
            None => raw,
        };
        utf8(field, text)
    }
    fn time(&mut self, field: &'static str) -> Result<Stamp> {
        let sec = self.i32(field)?;
        let nsec = self.u32(field)?;
        Ok(Stamp::from_sec_nsec(i64::from(sec), nsec))
    }
    fn header(&mut self) -> Result<Header> {
        let stamp = self.time("header.stamp")?;
        let frame_id = self.string("header.frame_id")?.to_owned();
        Ok(Header { stamp, frame_id })
    }
}
