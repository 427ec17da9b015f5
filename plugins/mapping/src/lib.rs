//! Mapping: BEV occupancy, frontiers, A* paths and the navigation topology.
//!
//! A pure core ([`Mapper`] over [`Bev`]) and a thin [`MappingNode`] shell. This stage builds
//! the minimal-but-real MoMa-LLM pipeline: occupancy from depth, frontiers, grid A*; the
//! Voronoi graph and door-based rooms come later and will fill the topology's graph.

pub mod astar;
pub mod bev;
pub mod components;
pub mod error;
pub mod frontier;
pub mod grid;
pub mod inflation;
pub mod mapper;
pub mod node;
pub mod planner;

pub use astar::{Traversal, FREE_COST, UNEXPLORED_COST};
pub use bev::{Bev, BevConfig, FrameStats, CLEAR_MIN_PASSES};
pub use error::MapError;
pub use frontier::{FrontierScratch, MIN_FRONTIER_CELLS};
pub use grid::{CellXY, GridGeometry};
pub use mapper::{MapConfig, Mapper, GRID_EXTENT_M};
pub use node::MappingNode;
pub use planner::{Goal, Planner};
