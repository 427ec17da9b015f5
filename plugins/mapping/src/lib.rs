//! Mapping: BEV occupancy, frontiers, A* paths and the navigation topology
