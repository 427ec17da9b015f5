//! Actuation: executes goals as cmd_vel and articulation requests within the Fetch limits
