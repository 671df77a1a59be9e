//! Vector tiles of an evaluation's frames (and its recording's GNSS track), made by PostGIS
//! (`ST_TileEnvelope` + `ST_AsMVTGeom` + `ST_AsMVT`, as martin does), and the extent a
//! TileJSON document announces.

use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// The deepest zoom served.
pub const MAX_ZOOM: u8 = 22;

/// The tile's coordinate space (MVT default) and the buffer around it, in those units.
pub const EXTENT: i32 = 4096;
pub const BUFFER: i32 = 64;

/// A tile address, checked: `z ≤ MAX_ZOOM`, `x, y < 2^z`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileId {
    pub z: u8,
    pub x: u32,
    pub y: u32,
}

impl TileId {
    /// The tile, or why it does not exist.
    pub fn new(z: u32, x: u32, y: u32) -> Result<Self> {
        if z > u32::from(MAX_ZOOM) {
            return Err(StoreError::Invalid(format!(
                "zoom {z} is over the maximum {MAX_ZOOM}"
            )));
        }
        let side = 1u64 << z;
        if u64::from(x) >= side || u64::from(y) >= side {
            return Err(StoreError::Invalid(format!(
                "tile {z}/{x}/{y} does not exist: at zoom {z}, x and y are below {side}"
            )));
        }
        Ok(Self { z: z as u8, x, y })
    }
}

/// The function of migration 0007: $1 z, $2 x, $3 y, $4 the evaluation, $5 the extent, $6 the
/// buffer.
const TILE: &str = "SELECT roadtruth_tile($1, $2, $3, $4, $5, $6)";

impl Store {
    /// The tile's MVT bytes: layer `frames` (points with frame_index, band — 0 unscored —,
    /// validation_pct, unscored_reason) and layer `track` (the recording's GNSS track). Empty
    /// when nothing is in the tile.
    pub async fn tile(&self, evaluation: Uuid, tile: TileId) -> Result<Vec<u8>> {
        Ok(sqlx::query_scalar(TILE)
            .bind(i32::from(tile.z))
            // Below 2^22: PostGIS takes them as integer.
            .bind(tile.x as i32)
            .bind(tile.y as i32)
            .bind(evaluation)
            .bind(EXTENT)
            .bind(BUFFER)
            .fetch_one(&self.pool)
            .await?)
    }

    /// `[west, south, east, north]` of an evaluation's located frames; `None` without any.
    pub async fn frame_extent(&self, evaluation: Uuid) -> Result<Option<[f64; 4]>> {
        let row: (Option<f64>, Option<f64>, Option<f64>, Option<f64>) = sqlx::query_as(
            "SELECT ST_XMin(e), ST_YMin(e), ST_XMax(e), ST_YMax(e)
             FROM (SELECT ST_Extent(geom)::geometry AS e FROM frames WHERE evaluation_id = $1) s",
        )
        .bind(evaluation)
        .fetch_one(&self.pool)
        .await?;
        Ok(match row {
            (Some(w), Some(s), Some(e), Some(n)) => Some([w, s, e, n]),
            _ => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_outside_the_pyramid_are_refused() {
        assert!(TileId::new(0, 0, 0).is_ok());
        assert!(TileId::new(22, (1 << 22) - 1, 0).is_ok());
        for ((z, x, y), why) in [
            ((23, 0, 0), "zoom 23 is over the maximum 22"),
            (
                (3, 8, 0),
                "tile 3/8/0 does not exist: at zoom 3, x and y are below 8",
            ),
            (
                (3, 0, 8),
                "tile 3/0/8 does not exist: at zoom 3, x and y are below 8",
            ),
        ] {
            match TileId::new(z, x, y) {
                Err(StoreError::Invalid(message)) => assert_eq!(message, why),
                other => panic!("{z}/{x}/{y} gave {other:?}, not StoreError::Invalid({why:?})"),
            }
        }
    }
}
