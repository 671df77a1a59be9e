//! A small Mapbox Vector Tile decoder (spec 2.1), written from the spec's protobuf schema for
//! the tests: layers, features, properties and point / line vertices in tile coordinates.

use std::collections::BTreeMap;

/// A property value.
#[derive(Debug, Clone, PartialEq)]
pub enum MvtValue {
    String(String),
    Float(f32),
    Double(f64),
    Int(i64),
    Uint(u64),
    Bool(bool),
}

impl MvtValue {
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Self::Float(v) => Some(f64::from(v)),
            Self::Double(v) => Some(v),
            Self::Int(v) => Some(v as f64),
            Self::Uint(v) => Some(v as f64),
            _ => None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Feature {
    /// 1 point, 2 line string, 3 polygon.
    pub geom_type: u64,
    pub properties: BTreeMap<String, MvtValue>,
    /// Every vertex (absolute tile coordinates).
    pub vertices: Vec<(i64, i64)>,
}

#[derive(Debug, Clone)]
pub struct Layer {
    pub version: u64,
    pub name: String,
    pub extent: u64,
    pub features: Vec<Feature>,
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    fn done(&self) -> bool {
        self.at >= self.bytes.len()
    }

    fn varint(&mut self) -> u64 {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.bytes[self.at];
            self.at += 1;
            value |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return value;
            }
        }
        panic!("varint longer than 10 bytes");
    }

    fn take(&mut self, n: usize) -> &'a [u8] {
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        out
    }

    /// (field, wire type, payload for length-delimited / fixed, or the varint value).
    fn field(&mut self) -> (u64, Field<'a>) {
        let key = self.varint();
        let field = match key & 7 {
            0 => Field::Varint(self.varint()),
            1 => Field::Bytes(self.take(8)),
            2 => {
                let n = self.varint() as usize;
                Field::Bytes(self.take(n))
            }
            5 => Field::Bytes(self.take(4)),
            w => panic!("wire type {w} is not used by MVT"),
        };
        (key >> 3, field)
    }
}

enum Field<'a> {
    Varint(u64),
    Bytes(&'a [u8]),
}

fn packed(bytes: &[u8]) -> Vec<u64> {
    let mut r = Reader::new(bytes);
    let mut out = Vec::new();
    while !r.done() {
        out.push(r.varint());
    }
    out
}

fn zigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

fn value(bytes: &[u8]) -> MvtValue {
    let mut r = Reader::new(bytes);
    let (number, field) = r.field();
    match (number, field) {
        (1, Field::Bytes(b)) => MvtValue::String(String::from_utf8(b.to_vec()).expect("utf-8")),
        (2, Field::Bytes(b)) => MvtValue::Float(f32::from_le_bytes(b.try_into().expect("4"))),
        (3, Field::Bytes(b)) => MvtValue::Double(f64::from_le_bytes(b.try_into().expect("8"))),
        (4, Field::Varint(v)) => MvtValue::Int(v as i64),
        (5, Field::Varint(v)) => MvtValue::Uint(v),
        (6, Field::Varint(v)) => MvtValue::Int(zigzag(v)),
        (7, Field::Varint(v)) => MvtValue::Bool(v != 0),
        (n, _) => panic!("value field {n} is not in the spec"),
    }
}

fn vertices(commands: &[u64]) -> Vec<(i64, i64)> {
    let (mut x, mut y) = (0i64, 0i64);
    let mut out = Vec::new();
    let mut i = 0;
    while i < commands.len() {
        let (id, count) = (commands[i] & 7, commands[i] >> 3);
        i += 1;
        match id {
            1 | 2 => {
                for _ in 0..count {
                    x += zigzag(commands[i]);
                    y += zigzag(commands[i + 1]);
                    i += 2;
                    out.push((x, y));
                }
            }
            7 => {}
            other => panic!("geometry command {other} is not in the spec"),
        }
    }
    out
}

/// The layers of a tile.
pub fn decode(tile: &[u8]) -> Vec<Layer> {
    let mut layers = Vec::new();
    let mut r = Reader::new(tile);
    while !r.done() {
        let (number, field) = r.field();
        let (3, Field::Bytes(layer)) = (number, field) else {
            panic!("tile field {number} is not a layer");
        };
        layers.push(decode_layer(layer));
    }
    layers
}

fn decode_layer(bytes: &[u8]) -> Layer {
    let mut r = Reader::new(bytes);
    let (mut version, mut name, mut extent) = (1, String::new(), 4096);
    let (mut keys, mut values, mut raw_features) = (Vec::new(), Vec::new(), Vec::new());
    while !r.done() {
        match r.field() {
            (15, Field::Varint(v)) => version = v,
            (1, Field::Bytes(b)) => name = String::from_utf8(b.to_vec()).expect("utf-8"),
            (2, Field::Bytes(b)) => raw_features.push(b),
            (3, Field::Bytes(b)) => keys.push(String::from_utf8(b.to_vec()).expect("utf-8")),
            (4, Field::Bytes(b)) => values.push(value(b)),
            (5, Field::Varint(v)) => extent = v,
            (n, _) => panic!("layer field {n} is not in the spec"),
        }
    }
    let features = raw_features
        .into_iter()
        .map(|bytes| {
            let mut r = Reader::new(bytes);
            let (mut geom_type, mut tags, mut geometry) = (0, Vec::new(), Vec::new());
            while !r.done() {
                match r.field() {
                    (1, Field::Varint(_)) => {}
                    (2, Field::Bytes(b)) => tags = packed(b),
                    (3, Field::Varint(v)) => geom_type = v,
                    (4, Field::Bytes(b)) => geometry = packed(b),
                    (n, _) => panic!("feature field {n} is not in the spec"),
                }
            }
            let properties = tags
                .chunks(2)
                .map(|kv| (keys[kv[0] as usize].clone(), values[kv[1] as usize].clone()))
                .collect();
            Feature {
                geom_type,
                properties,
                vertices: vertices(&geometry),
            }
        })
        .collect();
    Layer {
        version,
        name,
        extent,
        features,
    }
}
