//! The files of an evaluation: `frames.csv` (every frame), `frames.geojson` (RFC 7946, one
//! Point per geolocated frame), `summary.json` and `overlays/NNNNNN.jpg`. Everything is written
//! under a `.partial` name and renamed into place at the end, so a folder never holds a
//! half-written result next to a complete one.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{Map, Value, json};

use crate::EvalError;
use crate::record::{FrameRecord, csv_value};
use crate::summary::EvalSummary;

/// Streams results into a folder.
#[derive(Debug)]
pub struct Writer {
    dir: PathBuf,
    csv: BufWriter<File>,
    geojson: BufWriter<File>,
    overlays: PathBuf,
    header: Option<Vec<&'static str>>,
    features: usize,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> EvalError + '_ {
    move |source| EvalError::Output {
        path: path.display().to_string(),
        source,
    }
}

fn partial(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.partial"))
}

impl Writer {
    /// Creates the folder (and its parents) and the partial files.
    pub fn create(dir: &Path) -> Result<Self, EvalError> {
        fs::create_dir_all(dir).map_err(io(dir))?;
        let open = |name: &str| {
            let p = partial(dir, name);
            File::create(&p).map(BufWriter::new).map_err(io(&p))
        };
        let csv = open("frames.csv")?;
        let mut geojson = open("frames.geojson")?;
        geojson
            .write_all(b"{\"type\":\"FeatureCollection\",\"features\":[\n")
            .map_err(io(dir))?;
        let overlays = partial(dir, "overlays");
        if overlays.exists() {
            fs::remove_dir_all(&overlays).map_err(io(&overlays))?;
        }
        fs::create_dir_all(&overlays).map_err(io(&overlays))?;
        Ok(Self {
            dir: dir.to_owned(),
            csv,
            geojson,
            overlays,
            header: None,
            features: 0,
        })
    }

    /// Appends one frame.
    pub fn frame(
        &mut self,
        record: &FrameRecord,
        overlay_jpeg: Option<&[u8]>,
    ) -> Result<(), EvalError> {
        let fields = record.fields();
        let dir = self.dir.clone();
        if self.header.is_none() {
            let names: Vec<&'static str> = fields.iter().map(|(n, _)| *n).collect();
            writeln!(self.csv, "{}", names.join(",")).map_err(io(&dir))?;
            self.header = Some(names);
        }
        let row: Vec<String> = fields.iter().map(|(_, v)| csv_value(v)).collect();
        writeln!(self.csv, "{}", row.join(",")).map_err(io(&dir))?;
        if let Some(p) = &record.position {
            let properties: Map<String, Value> =
                fields.into_iter().map(|(n, v)| (n.to_owned(), v)).collect();
            let feature = json!({
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [p.longitude_deg, p.latitude_deg]},
                "properties": properties,
            });
            if self.features > 0 {
                self.geojson.write_all(b",\n").map_err(io(&dir))?;
            }
            serde_json::to_writer(&mut self.geojson, &feature).map_err(|e| io(&dir)(e.into()))?;
            self.features += 1;
        }
        if let Some(jpeg) = overlay_jpeg {
            let path = self.overlays.join(format!("{:06}.jpg", record.index));
            fs::write(&path, jpeg).map_err(io(&path))?;
        }
        Ok(())
    }

    /// Writes the summary and moves everything into place.
    pub fn finish(mut self, summary: &EvalSummary) -> Result<(), EvalError> {
        let dir = self.dir.clone();
        self.geojson.write_all(b"\n]}\n").map_err(io(&dir))?;
        self.csv.flush().map_err(io(&dir))?;
        self.geojson.flush().map_err(io(&dir))?;
        let text = serde_json::to_string_pretty(summary).map_err(|e| io(&dir)(e.into()))?;
        fs::write(partial(&dir, "summary.json"), text + "\n").map_err(io(&dir))?;
        for name in ["frames.csv", "frames.geojson", "summary.json"] {
            let to = dir.join(name);
            fs::rename(partial(&dir, name), &to).map_err(io(&to))?;
        }
        let to = dir.join("overlays");
        if to.exists() {
            fs::remove_dir_all(&to).map_err(io(&to))?;
        }
        fs::rename(&self.overlays, &to).map_err(io(&to))?;
        Ok(())
    }
}
