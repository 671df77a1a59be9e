//! The few pieces of the protobuf wire format that roadtruth needs to read and write ONNX
//! models by hand (`onnx.proto`'s field numbers are named where they are used): fields of one
//! message, read without copying, and the two encodings it writes.

/// One field of a protobuf message: its number, wire type, value (a varint's, or the bytes of
/// a length-delimited or fixed-width field) and its whole encoding.
pub(crate) struct Field<'a> {
    pub number: u64,
    pub wire: u64,
    pub varint: Option<u64>,
    pub bytes: &'a [u8],
    pub raw: &'a [u8],
}

impl Field<'_> {
    pub fn is_len(&self) -> bool {
        self.wire == 2
    }
}

pub(crate) fn read_varint(b: &[u8]) -> Option<(u64, &[u8])> {
    let mut v = 0u64;
    for (i, &byte) in b.iter().enumerate().take(10) {
        v |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Some((v, &b[i + 1..]));
        }
    }
    None
}

/// The fields of one message; `None` where the bytes are not a well-formed protobuf.
pub(crate) fn parse(mut b: &[u8]) -> Option<Vec<Field<'_>>> {
    let mut out = Vec::new();
    while !b.is_empty() {
        let start = b;
        let (key, rest) = read_varint(b)?;
        let (varint_value, bytes, rest) = match key & 7 {
            0 => {
                let (v, rest) = read_varint(rest)?;
                (Some(v), &b""[..], rest)
            }
            1 => (None, rest.get(..8)?, rest.get(8..)?),
            2 => {
                let (n, rest) = read_varint(rest)?;
                let n = usize::try_from(n).ok()?;
                (None, rest.get(..n)?, rest.get(n..)?)
            }
            5 => (None, rest.get(..4)?, rest.get(4..)?),
            _ => return None,
        };
        let used = start.len() - rest.len();
        out.push(Field {
            number: key >> 3,
            wire: key & 7,
            varint: varint_value,
            bytes,
            raw: &start[..used],
        });
        b = rest;
    }
    Some(out)
}

pub(crate) fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

pub(crate) fn varint_field(out: &mut Vec<u8>, field: u64, v: u64) {
    varint(out, field << 3);
    varint(out, v);
}

pub(crate) fn bytes_field(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    varint(out, (field << 3) | 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}
