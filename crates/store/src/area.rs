//! Where a query looks: a bbox, a polygon (GeoJSON, checked), or a saved region.
//!
//! Every shape is checked before it reaches a statement that uses it: the GeoJSON structure
//! and the WGS 84 ranges here, in Rust, then validity (`ST_IsValid`, so a self-intersecting
//! bowtie is refused) by PostGIS in [`Store::shape`]. A [`Shape`] can only be had from there,
//! so a statement never sees a geometry that PostGIS would refuse halfway through.

use serde_json::Value;
use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// The most vertices a polygon may have (its rings together).
pub const MAX_VERTICES: usize = 10_000;

/// A rectangle in WGS 84 degrees, west ≤ east and south ≤ north (no antimeridian crossing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bbox {
    pub min_lon: f64,
    pub min_lat: f64,
    pub max_lon: f64,
    pub max_lat: f64,
}

impl Bbox {
    /// A bbox from `[min_lon, min_lat, max_lon, max_lat]`, refused when a value is out of
    /// range or a minimum is above its maximum.
    pub fn new(min_lon: f64, min_lat: f64, max_lon: f64, max_lat: f64) -> Result<Self> {
        for (what, lon, lat) in [("min", min_lon, min_lat), ("max", max_lon, max_lat)] {
            check_position(lon, lat)
                .map_err(|e| StoreError::Invalid(format!("bbox {what}: {e}")))?;
        }
        if min_lon > max_lon {
            return Err(StoreError::Invalid(format!(
                "bbox min longitude {min_lon} is east of max longitude {max_lon}"
            )));
        }
        if min_lat > max_lat {
            return Err(StoreError::Invalid(format!(
                "bbox min latitude {min_lat} is north of max latitude {max_lat}"
            )));
        }
        Ok(Self {
            min_lon,
            min_lat,
            max_lon,
            max_lat,
        })
    }

    /// The corners as bound into SQL (`ST_MakeEnvelope($1[1], …, 4326)`).
    #[must_use]
    pub fn corners(&self) -> [f64; 4] {
        [self.min_lon, self.min_lat, self.max_lon, self.max_lat]
    }
}

impl std::str::FromStr for Bbox {
    type Err = StoreError;

    /// `minlon,minlat,maxlon,maxlat`.
    fn from_str(s: &str) -> Result<Self> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let [a, b, c, d] = parts.as_slice() else {
            return Err(StoreError::Invalid(format!(
                "bbox {s:?} is not four numbers minlon,minlat,maxlon,maxlat"
            )));
        };
        let number = |t: &str| {
            t.parse::<f64>()
                .map_err(|_| StoreError::Invalid(format!("bbox value {t:?} is not a number")))
        };
        Self::new(number(a)?, number(b)?, number(c)?, number(d)?)
    }
}

/// A polygon's rings of `[lon, lat]` positions, its exterior first.
pub type Polygon = Vec<Vec<[f64; 2]>>;

/// A Polygon or MultiPolygon that PostGIS found valid, as GeoJSON text (WGS 84).
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    geojson: String,
    /// The values the text was written from: polygons, each its rings of [lon, lat].
    polygons: Vec<Polygon>,
}

impl Shape {
    /// The GeoJSON text bound into SQL (`ST_GeomFromGeoJSON`).
    #[must_use]
    pub fn geojson(&self) -> &str {
        &self.geojson
    }

    /// The polygons' rings as the text holds them. The text is each value's shortest form that
    /// reads back as it, so PostGIS, reading the text, holds exactly these values.
    #[must_use]
    pub fn polygons(&self) -> &[Polygon] {
        &self.polygons
    }
}

/// Where a query looks.
#[derive(Debug, Clone, PartialEq)]
pub enum Area {
    Bbox(Bbox),
    Shape(Shape),
    /// A saved region, by id.
    Region(Uuid),
}

/// The three parameters an area is bound as: bbox corners, GeoJSON, region id (one is set).
pub(crate) type AreaParams<'a> = (Option<Vec<f64>>, Option<&'a str>, Option<Uuid>);

impl Area {
    pub(crate) fn params(&self) -> AreaParams<'_> {
        match self {
            Self::Bbox(b) => (Some(b.corners().to_vec()), None, None),
            Self::Shape(s) => (None, Some(s.geojson()), None),
            Self::Region(id) => (None, None, Some(*id)),
        }
    }
}

/// The SQL of each kind of area from its parameter `$N`: bbox corners (float8[4]), GeoJSON
/// text, a saved region's id. Each is strict (null in, null out).
macro_rules! bbox_sql {
    ($b:literal) => {
        concat!(
            "ST_MakeEnvelope(($",
            $b,
            "::float8[])[1], ($",
            $b,
            "::float8[])[2], ($",
            $b,
            "::float8[])[3], ($",
            $b,
            "::float8[])[4], 4326)"
        )
    };
}
macro_rules! shape_sql {
    ($g:literal) => {
        concat!("ST_SetSRID(ST_GeomFromGeoJSON($", $g, "::text), 4326)")
    };
}
macro_rules! region_sql {
    ($r:literal) => {
        concat!("(SELECT geom FROM regions WHERE id = $", $r, "::uuid)")
    };
}

/// The SQL of an area from its three parameters, `$B` corners, `$G` GeoJSON, `$R` region:
/// each part is strict, so the one given wins.
macro_rules! area_sql {
    ($b:literal, $g:literal, $r:literal) => {
        concat!(
            "coalesce(",
            crate::area::bbox_sql!($b),
            ", ",
            crate::area::shape_sql!($g),
            ", ",
            crate::area::region_sql!($r),
            ")"
        )
    };
}
pub(crate) use {area_sql, bbox_sql, region_sql, shape_sql};

fn check_position(lon: f64, lat: f64) -> std::result::Result<(), String> {
    if !lon.is_finite() || !lat.is_finite() {
        return Err(format!("({lon}, {lat}) is not a finite position"));
    }
    if !(-180.0..=180.0).contains(&lon) {
        return Err(format!("longitude {lon} is outside -180..180"));
    }
    if !(-90.0..=90.0).contains(&lat) {
        return Err(format!("latitude {lat} is outside -90..90"));
    }
    Ok(())
}

/// The structure of a GeoJSON Polygon or MultiPolygon geometry: closed rings of at least four
/// positions, WGS 84 ranges, at most [`MAX_VERTICES`]. Returns the canonical text (only `type`
/// and `coordinates`, positions in 2D) and the values it was written from.
pub(crate) fn polygon_geojson(geometry: &Value) -> Result<(String, Vec<Polygon>)> {
    let invalid = |m: String| StoreError::Invalid(format!("polygon: {m}"));
    let object = geometry
        .as_object()
        .ok_or_else(|| invalid("a GeoJSON geometry object is expected".into()))?;
    let kind = object.get("type").and_then(Value::as_str).unwrap_or("");
    let coordinates = object
        .get("coordinates")
        .ok_or_else(|| invalid("the geometry has no coordinates".into()))?;
    let polygons: Vec<&Value> = match kind {
        "Polygon" => vec![coordinates],
        "MultiPolygon" => coordinates
            .as_array()
            .ok_or_else(|| invalid("MultiPolygon coordinates must be an array".into()))?
            .iter()
            .collect(),
        other => {
            return Err(invalid(format!(
                "the geometry type is {other:?}; Polygon or MultiPolygon is expected"
            )));
        }
    };
    if polygons.is_empty() {
        return Err(invalid("the MultiPolygon has no polygons".into()));
    }
    let mut vertices = 0usize;
    let mut out = Vec::with_capacity(polygons.len());
    for (p, polygon) in polygons.iter().enumerate() {
        let rings = polygon
            .as_array()
            .filter(|r| !r.is_empty())
            .ok_or_else(|| invalid(format!("polygon {p} has no rings")))?;
        let mut out_rings = Vec::with_capacity(rings.len());
        for (r, ring) in rings.iter().enumerate() {
            let positions = ring
                .as_array()
                .ok_or_else(|| invalid(format!("polygon {p} ring {r} is not an array")))?;
            if positions.len() < 4 {
                return Err(invalid(format!(
                    "polygon {p} ring {r} has {} positions; a closed ring needs at least 4",
                    positions.len()
                )));
            }
            vertices += positions.len();
            if vertices > MAX_VERTICES {
                return Err(invalid(format!("more than {MAX_VERTICES} vertices")));
            }
            let mut out_ring = Vec::with_capacity(positions.len());
            for (i, position) in positions.iter().enumerate() {
                let numbers: Option<Vec<f64>> = position
                    .as_array()
                    .map(|a| a.iter().map(Value::as_f64).collect())
                    .unwrap_or_default();
                let lon_lat = match numbers.as_deref() {
                    Some([lon, lat] | [lon, lat, _]) => (*lon, *lat),
                    _ => {
                        return Err(invalid(format!(
                            "polygon {p} ring {r} position {i} is not [longitude, latitude]"
                        )));
                    }
                };
                check_position(lon_lat.0, lon_lat.1)
                    .map_err(|e| invalid(format!("polygon {p} ring {r} position {i}: {e}")))?;
                out_ring.push([lon_lat.0, lon_lat.1]);
            }
            if out_ring.first() != out_ring.last() {
                return Err(invalid(format!(
                    "polygon {p} ring {r} is not closed (its last position differs from its first)"
                )));
            }
            out_rings.push(out_ring);
        }
        out.push(out_rings);
    }
    let canonical = if kind == "Polygon" {
        serde_json::json!({"type": "Polygon", "coordinates": out[0]})
    } else {
        serde_json::json!({"type": "MultiPolygon", "coordinates": out})
    };
    Ok((canonical.to_string(), out))
}

impl Store {
    /// A GeoJSON Polygon or MultiPolygon as a [`Shape`], refused (with the reason PostGIS
    /// gives, e.g. "Self-intersection[…]") when it is malformed, out of range or not valid.
    pub async fn shape(&self, geometry: &Value) -> Result<Shape> {
        let (geojson, polygons) = polygon_geojson(geometry)?;
        // The reason only for an invalid polygon: it is a second validity check.
        let reason: Option<String> = sqlx::query_scalar(
            "SELECT CASE WHEN ST_IsValid(g) THEN NULL ELSE ST_IsValidReason(g) END
             FROM (SELECT ST_GeomFromGeoJSON($1::text) AS g) s",
        )
        .bind(&geojson)
        .fetch_one(&self.pool)
        .await?;
        if let Some(reason) = reason {
            return Err(StoreError::Invalid(format!(
                "polygon is not valid: {reason}"
            )));
        }
        Ok(Shape { geojson, polygons })
    }

    /// Refuses an area naming a region that does not exist.
    pub async fn check_area(&self, area: &Area) -> Result<()> {
        if let Area::Region(id) = area {
            let found: bool =
                sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM regions WHERE id = $1)")
                    .bind(id)
                    .fetch_one(&self.pool)
                    .await?;
            if !found {
                return Err(StoreError::NotFound {
                    what: "region",
                    id: id.to_string(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    #[allow(
        clippy::float_cmp,
        reason = "the parsed values must be exactly the text's"
    )]
    fn a_bbox_parses_and_refuses_min_above_max_and_out_of_range_values() {
        let b: Bbox = "151.1,-33.9,151.2,-33.8".parse().expect("bbox");
        assert_eq!(b.corners(), [151.1, -33.9, 151.2, -33.8]);
        for (bad, why) in [
            (
                "151.2,-33.9,151.1,-33.8",
                "bbox min longitude 151.2 is east of max longitude 151.1",
            ),
            (
                "151.1,-33.8,151.2,-33.9",
                "bbox min latitude -33.8 is north of max latitude -33.9",
            ),
            (
                "181,0,182,1",
                "bbox min: longitude 181 is outside -180..180",
            ),
            ("0,-91,1,0", "bbox min: latitude -91 is outside -90..90"),
            (
                "1,2,3",
                "bbox \"1,2,3\" is not four numbers minlon,minlat,maxlon,maxlat",
            ),
            ("a,b,c,d", "bbox value \"a\" is not a number"),
            ("NaN,0,1,1", "bbox min: (NaN, 0) is not a finite position"),
        ] {
            match bad.parse::<Bbox>() {
                Err(StoreError::Invalid(message)) => assert_eq!(message, why, "{bad}"),
                other => panic!("{bad} gave {other:?}, not StoreError::Invalid({why:?})"),
            }
        }
    }

    #[test]
    fn polygons_need_closed_rings_in_range_and_a_polygon_type() {
        let square = json!({"type": "Polygon", "coordinates": [[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]]});
        let canonical: Value =
            serde_json::from_str(&polygon_geojson(&square).expect("square").0).expect("JSON");
        assert_eq!(canonical, square);
        let open = json!({"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [1, 1], [0, 1]]]});
        let far = json!({"type": "Polygon", "coordinates": [[[0, 0], [200, 0], [1, 1], [0, 0]]]});
        let point = json!({"type": "Point", "coordinates": [0, 0]});
        let text =
            json!({"type": "Polygon", "coordinates": [[["a", 0], [1, 0], [1, 1], ["a", 0]]]});
        for (bad, says) in [
            (open, "not closed"),
            (far, "outside -180..180"),
            (point, "Polygon or MultiPolygon"),
            (text, "not [longitude, latitude]"),
        ] {
            let e = polygon_geojson(&bad).expect_err("refused").to_string();
            assert!(e.contains(says), "{e}");
        }
    }
}
