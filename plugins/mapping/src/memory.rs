//! What mapping saves to the robot's store and takes back after a restart: the grid (its
//! geometry, the explored cells with their wall layer and obstacle heights) and what the
//! mapper knows of the objects (boxes, categories and viewpoints, doors' open states)
//! and the robot's last pose. The inflation and the planner's passage layer are derived
//! again, cell by cell, as the frames built them.

use std::collections::BTreeMap;

use cmar_msgs::codec::{decode_value, encode_value};
use cmar_msgs::{Aabb3, Cell, Pose2};
use serde::{Deserialize, Serialize};

use crate::bev::{Bev, BevConfig};
use crate::grid::GridGeometry;

/// The layout of a saved map; a change of any field is a new version.
pub const MEMORY_VERSION: u16 = 1;

/// The grid cropped to its explored bounding box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridMemory {
    pub origin: [f64; 2],
    pub resolution: f64,
    pub width: u32,
    pub height: u32,
    /// Min col, min row, max col, max row of the explored cells.
    pub bounds: [i32; 4],
    /// `Cell` values of the bounding box, row-major.
    pub cells: Vec<u8>,
    /// Indices (into the bounding box) of the cells in the wall layer.
    pub walls: Vec<u32>,
    /// Obstacle heights (cm) of the occupied cells, in their order in `cells`.
    pub spans: Vec<[u8; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMemory {
    pub grid: Option<GridMemory>,
    pub objects: BTreeMap<u32, Aabb3>,
    pub meta: BTreeMap<u32, (String, [f64; 2])>,
    pub door_open: BTreeMap<u32, bool>,
    pub robot: Option<Pose2>,
}

impl MapMemory {
    pub fn encode(&self) -> Result<Vec<u8>, String> {
        encode_value(self)
    }

    /// A saved map read back whole, or why not.
    pub fn decode(version: u16, bytes: &[u8]) -> Result<Self, String> {
        if version != MEMORY_VERSION {
            return Err(format!(
                "the map memory is version {version}; this build reads version {MEMORY_VERSION}"
            ));
        }
        decode_value(bytes).map_err(|e| format!("the map memory: {e}"))
    }

    /// One line for logs and `cmar memory show`.
    pub fn summary(&self) -> String {
        let grid = match &self.grid {
            Some(g) => {
                let explored = g
                    .cells
                    .iter()
                    .filter(|&&c| c != Cell::Unexplored as u8)
                    .count();
                let area = explored as f64 * g.resolution * g.resolution;
                format!("{area:.1} m² explored, {} wall cells", g.walls.len())
            }
            None => "no grid".into(),
        };
        format!("{grid}, {} objects", self.objects.len())
    }
}

fn cell_of(byte: u8) -> Option<Cell> {
    [Cell::Unexplored, Cell::Free, Cell::Occupied]
        .into_iter()
        .find(|c| *c as u8 == byte)
}

impl Bev {
    /// The explored part of the grid, or None before anything is explored.
    pub fn memory(&self) -> Option<GridMemory> {
        let [c0, r0, c1, r1] = self.bounds()?;
        let geom = self.geometry();
        let w = (c1 - c0 + 1) as usize;
        let (mut cells, mut walls, mut spans) = (Vec::new(), Vec::new(), Vec::new());
        for r in r0..=r1 {
            let row = geom.index((c0, r));
            for i in row..row + w {
                if self.is_wall(i) {
                    walls.push(cells.len() as u32);
                }
                let cell = self.cell(i);
                if cell == Cell::Occupied {
                    spans.push(self.span(i));
                }
                cells.push(cell as u8);
            }
        }
        Some(GridMemory {
            origin: geom.origin,
            resolution: geom.resolution,
            width: geom.width,
            height: geom.height,
            bounds: [c0, r0, c1, r1],
            cells,
            walls,
            spans,
        })
    }

    /// The grid `m` describes under `cfg`, every derived layer rebuilt; refused when it
    /// was made at another resolution or size, or its parts disagree.
    pub fn from_memory(cfg: BevConfig, m: &GridMemory) -> Result<Self, String> {
        let fresh = GridGeometry::centred([0.0, 0.0], cfg.resolution, cfg.extent_m);
        if m.resolution != cfg.resolution || m.width != fresh.width || m.height != fresh.height {
            return Err(format!(
                "the saved map is {}x{} cells of {} m; the parameters make {}x{} of {} m",
                m.width, m.height, m.resolution, fresh.width, fresh.height, cfg.resolution
            ));
        }
        if !(m.origin[0].is_finite() && m.origin[1].is_finite()) {
            return Err("the saved map's origin is not finite".into());
        }
        let [c0, r0, c1, r1] = m.bounds;
        let inside = |c: i32, r: i32| c >= 0 && r >= 0 && c < m.width as i32 && r < m.height as i32;
        if c0 > c1 || r0 > r1 || !inside(c0, r0) || !inside(c1, r1) {
            return Err(format!(
                "the saved map's bounds {:?} are outside it",
                m.bounds
            ));
        }
        let w = (c1 - c0 + 1) as usize;
        let n = w * (r1 - r0 + 1) as usize;
        if m.cells.len() != n {
            return Err(format!(
                "the saved map has {} cells for a {n}-cell box",
                m.cells.len()
            ));
        }
        let geom = GridGeometry {
            origin: m.origin,
            resolution: m.resolution,
            width: m.width,
            height: m.height,
        };
        let mut bev = Bev::with_geometry(cfg, geom);
        let mut spans = m.spans.iter();
        for (k, &byte) in m.cells.iter().enumerate() {
            let cell = cell_of(byte).ok_or_else(|| format!("saved map cell {k} is {byte}"))?;
            let xy = (c0 + (k % w) as i32, r0 + (k / w) as i32);
            bev.set(xy, cell);
            if cell == Cell::Occupied {
                let span = spans
                    .next()
                    .ok_or("the saved map has fewer heights than occupied cells")?;
                bev.set_span(geom.index(xy), *span);
            }
        }
        if spans.next().is_some() {
            return Err("the saved map has more heights than occupied cells".into());
        }
        for &k in &m.walls {
            let k = k as usize;
            if k >= n || m.cells[k] != Cell::Occupied as u8 {
                return Err(format!(
                    "saved wall cell {k} is not an occupied cell of the map"
                ));
            }
            bev.set_wall((c0 + (k % w) as i32, r0 + (k / w) as i32));
        }
        Ok(bev)
    }
}
