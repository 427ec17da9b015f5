//! `cmar scene`: checking scene files.

use std::path::PathBuf;

use anyhow::Result;
use cmar_sim::Scene;

#[derive(clap::Subcommand, Debug)]
pub enum SceneCommand {
    /// Validate a scene file; a fault is reported with its JSON path.
    Validate {
        file: PathBuf,
    },
}

pub fn run(cmd: &SceneCommand) -> Result<()> {
    match cmd {
        SceneCommand::Validate { file } => {
            let scene = Scene::load(file)?;
            let count = |k| scene.objects.iter().filter(|o| o.kind == k).count();
            println!(
                "{}: ok ({} rooms, {} doors, {} walls, {} containers, {} movables, {} fixtures)",
                file.display(),
                scene.rooms.len(),
                scene.doors.len(),
                scene.walls.len(),
                count(cmar_sim::ObjectKind::Container),
                count(cmar_sim::ObjectKind::Movable),
                count(cmar_sim::ObjectKind::Fixture),
            );
            Ok(())
        }
    }
}
