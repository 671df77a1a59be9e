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
    /// The folder did not exist before: a run that does not finish removes it again.
    created_dir: bool,
    /// Set once everything is in place; until then dropping the writer removes the partials.
    finished: bool,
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
        let created_dir = !dir.exists();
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
        Ok(Self {
            dir: dir.to_owned(),
            csv,
            geojson,
            overlays,
            header: None,
            features: 0,
            created_dir,
            finished: false,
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
            if !self.overlays.exists() {
                // Made with the first overlay: a run without overlays makes no folder.
                fs::create_dir_all(&self.overlays).map_err(io(&self.overlays))?;
            }
            let path = self.overlays.join(format!("{:06}.jpg", record.index));
            fs::write(&path, jpeg).map_err(io(&path))?;
        }
        Ok(())
    }

    /// Writes the summary and moves everything into place.
    pub fn finish(mut self, summary: &EvalSummary) -> Result<(), EvalError> {
        let dir = self.dir.clone();
        if self.header.is_none() {
            // No frame came out: the file still says what its columns are.
            writeln!(self.csv, "{}", FrameRecord::field_names().join(",")).map_err(io(&dir))?;
        }
        self.geojson.write_all(b"\n]}\n").map_err(io(&dir))?;
        self.csv.flush().map_err(io(&dir))?;
        self.geojson.flush().map_err(io(&dir))?;
        let text = serde_json::to_string_pretty(summary).map_err(|e| io(&dir)(e.into()))?;
        fs::write(partial(&dir, "summary.json"), text + "\n").map_err(io(&dir))?;
        for name in ["frames.csv", "frames.geojson", "summary.json"] {
            let to = dir.join(name);
            fs::rename(partial(&dir, name), &to).map_err(io(&to))?;
        }
        // An earlier run's overlays are replaced, also by none.
        let to = dir.join("overlays");
        if to.exists() {
            fs::remove_dir_all(&to).map_err(io(&to))?;
        }
        if self.overlays.exists() {
            fs::rename(&self.overlays, &to).map_err(io(&to))?;
        }
        self.finished = true;
        Ok(())
    }
}

impl Drop for Writer {
    /// A run that stopped (an error, a cancel, Ctrl-C) leaves no partial file behind; complete
    /// results of an earlier run in the same folder stay as they were.
    fn drop(&mut self) {
        if self.finished {
            return;
        }
        for name in ["frames.csv", "frames.geojson", "summary.json"] {
            let _ = fs::remove_file(partial(&self.dir, name));
        }
        let _ = fs::remove_dir_all(&self.overlays);
        if self.created_dir {
            // Only when empty: nothing else was there.
            let _ = fs::remove_dir(&self.dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summary::tests::provenance;
    use roadtruth_pipeline::Params;

    #[test]
    fn frames_csv_has_its_header_also_without_frames_and_a_dropped_writer_leaves_nothing() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("empty");
        let writer = Writer::create(&dir).expect("writer");
        let summary = EvalSummary::of(&[], &Params::default(), provenance());
        writer.finish(&summary).expect("finished");
        let csv = fs::read_to_string(dir.join("frames.csv")).expect("csv");
        assert_eq!(csv, format!("{}\n", FrameRecord::field_names().join(",")));
        assert!(csv.starts_with("frame_index,stamp_ns,") && csv.contains(",suggested_condition"));
        assert!(!dir.join("overlays").exists(), "no overlay, no folder");

        // A run that stops before finishing: its partials go, and so does the folder it made.
        let stopped = tmp.path().join("stopped");
        let writer = Writer::create(&stopped).expect("writer");
        assert!(stopped.join("frames.csv.partial").exists());
        drop(writer);
        assert!(!stopped.exists(), "nothing left behind");
    }
}
