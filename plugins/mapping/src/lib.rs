//! Mapping: BEV occupancy, frontiers, A* paths and the navigation topology.
//!
//! A pure core ([`Mapper`] over [`Bev`]) and a thin [`MappingNode`] shell: MoMa-LLM's map
//! pipeline — occupancy from depth, the sparse Voronoi graph of free space (`voronoi`),
//! door-based and constriction-based rooms (`rooms`), frontiers labelled by room
//! footprint and object nodes (`topology`), and grid A* paths.

pub mod astar;
pub mod bev;
pub mod clearance;
pub mod components;
pub mod error;
pub mod footprints;
pub mod frontier;
pub mod grid;
pub mod inflation;
pub mod mapper;
pub mod memory;
pub mod node;
pub mod planner;
pub mod rooms;
pub mod rowbits;
pub mod thinning;
pub mod topology;
pub mod voronoi;

pub use astar::{Traversal, FREE_COST, UNEXPLORED_COST};
pub use bev::{Bev, BevConfig, FrameStats, CLEAR_MIN_PASSES};
pub use error::MapError;
pub use frontier::{FrontierScratch, MIN_FRONTIER_CELLS};
pub use grid::{CellXY, GridGeometry};
pub use mapper::{MapConfig, Mapper, DOOR_CATEGORY, GRID_EXTENT_M};
pub use memory::{MapMemory, MEMORY_VERSION};
pub use node::MappingNode;
pub use planner::{Goal, Planner};
pub use rooms::{RoomSegmentation, Segmentation};
pub use topology::{ObjectPlace, Topology};
pub use voronoi::{GraphVertex, VoronoiGraph};
