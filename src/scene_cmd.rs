//! `cmar scene` (validate, gen, import-procthor, show) and `cmar episodes gen`: the
//! benchmark's worlds and its episode files.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use cmar_sim::placement::PlacementModel;
use cmar_sim::procthor::{import_index, read_houses, AssetDb};
use cmar_sim::{Scene, Task};

#[derive(clap::Subcommand, Debug)]
pub enum SceneCommand {
    /// Validate a scene file; a fault is reported with its JSON path.
    #[command(after_help = "Example: cmar scene validate config/scenes/fixture_house.json")]
    Validate { file: PathBuf },
    /// Generate a procedural house (4–10 rooms, open layouts, furnished, populated from
    /// ProcTHOR's placement tables).
    #[command(after_help = "Example: cmar scene gen --seed 101 --out /tmp/house.json")]
    Gen {
        #[arg(long)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "config/cmar.toml")]
        params: PathBuf,
    },
    /// Import one house of a ProcTHOR `.jsonl.gz` file as a scene spec.
    #[command(
        after_help = "Example: cmar scene import-procthor houses.jsonl.gz --index 7 --out /tmp/procthor-7.json"
    )]
    ImportProcthor {
        houses: PathBuf,
        #[arg(long)]
        index: usize,
        #[arg(long)]
        out: PathBuf,
        /// ProcTHOR asset database (default: the one scripts/setup.sh fetched).
        #[arg(long)]
        assets: Option<PathBuf>,
    },
    /// Draw a scene top-down (rooms by type, doors, containers, movables, labels) as PNG.
    #[command(
        after_help = "Example: cmar scene show config/scenes/fixture_house.json --out /tmp/house.png"
    )]
    Show {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::Subcommand, Debug)]
pub enum EpisodesCommand {
    /// Draw seeded episode files: `DIR/<house>-<task>[-l<level>]-<k>.json`.
    #[command(
        after_help = "Example: cmar episodes gen --task nts --level 2 --houses test --out /tmp/episodes"
    )]
    Gen(EpisodesGenArgs),
    /// Check that each episode's target can be seen: a scripted visit (reach its
    /// container, open it, look with head and torso) under the simulator's own rules.
    #[command(after_help = "Example: cmar episodes check /tmp/episodes")]
    Check(EpisodesCheckArgs),
}

#[derive(clap::Args, Debug)]
pub struct EpisodesCheckArgs {
    /// Episode files, or directories of them (*.json).
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct EpisodesGenArgs {
    #[arg(long, value_enum)]
    pub task: TaskArg,
    /// Memory level of NTS / TR: 1, 2, 3 = none / half / all container contents known.
    #[arg(long, default_value_t = 1)]
    pub level: u8,
    /// Houses: train, test, procthor, a ProcTHOR .jsonl.gz or scene files, comma-separated.
    #[arg(long, default_value = "test", value_delimiter = ',')]
    pub houses: Vec<String>,
    #[arg(long, default_value_t = 25)]
    pub per_house: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskArg {
    Ios,
    Nts,
    Tr,
}

impl From<TaskArg> for Task {
    fn from(t: TaskArg) -> Self {
        match t {
            TaskArg::Ios => Task::Ios,
            TaskArg::Nts => Task::Nts,
            TaskArg::Tr => Task::Tr,
        }
    }
}

fn write(path: &Path, text: &str) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn summary(scene: &Scene) -> String {
    let count = |k| scene.objects.iter().filter(|o| o.kind == k).count();
    format!(
        "{} rooms, {} doors, {} walls, {} containers, {} movables, {} fixtures",
        scene.rooms.len(),
        scene.doors.len(),
        scene.walls.len(),
        count(cmar_sim::ObjectKind::Container),
        count(cmar_sim::ObjectKind::Movable),
        count(cmar_sim::ObjectKind::Fixture),
    )
}

pub fn run(cmd: &SceneCommand) -> Result<()> {
    match cmd {
        SceneCommand::Validate { file } => {
            let scene = Scene::load(file)?;
            println!("{}: ok ({})", file.display(), summary(&scene));
        }
        SceneCommand::Gen { seed, out, params } => {
            let params = cmar_harness::net::load_params(params)?;
            let model = PlacementModel::procthor()?;
            let started = Instant::now();
            let scene = cmar_harness::houses::procedural(*seed, &model, &params)?;
            let took = started.elapsed().as_secs_f64();
            write(out, &scene.to_json())?;
            println!(
                "{}: {} in {took:.3} s ({})",
                out.display(),
                scene.name,
                summary(&scene)
            );
        }
        SceneCommand::ImportProcthor {
            houses,
            index,
            out,
            assets,
        } => {
            let db_path = assets.clone().unwrap_or_else(AssetDb::default_path);
            let db = AssetDb::load(&db_path)?;
            let houses = read_houses(houses)?;
            let scene = import_index(&houses, *index, &db)?;
            write(out, &scene.to_json())?;
            println!("{}: {} ({})", out.display(), scene.name, summary(&scene));
        }
        SceneCommand::Show { file, out } => {
            let scene = Scene::load(file)?;
            let picture = cmar_sim::show::show(&scene);
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)?;
            }
            picture
                .save(out)
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "{}: {} × {} px",
                out.display(),
                picture.width(),
                picture.height()
            );
        }
    }
    Ok(())
}

pub fn run_episodes(cmd: &EpisodesCommand) -> Result<()> {
    let args = match cmd {
        EpisodesCommand::Gen(args) => args,
        EpisodesCommand::Check(args) => return check_episodes(args),
    };
    let params = cmar_harness::net::load_params(&args.params)?;
    let model = PlacementModel::procthor()?;
    let houses = cmar_harness::houses::resolve(&args.houses, &params)?;
    let task: Task = args.task.into();
    let mut written = 0;
    let mut relocations = (0usize, 0usize);
    for (h, house) in houses.iter().enumerate() {
        let episodes = cmar_bench::suites::draw(
            house,
            h,
            task,
            args.level,
            args.per_house,
            args.seed,
            &model,
            &params,
        )?;
        for (k, ep) in episodes.iter().enumerate() {
            let level = ep.level.map(|l| format!("-l{l}")).unwrap_or_default();
            let name = format!("{}-{:?}{level}-{k:03}.json", house.name, task).to_lowercase();
            write(&args.out.join(name), &ep.to_json())?;
            written += 1;
            if let Some(same) = cmar_bench::suites::relocation_stayed_in_room(ep) {
                relocations.0 += usize::from(same);
                relocations.1 += 1;
            }
        }
    }
    println!("{written} episodes written to {}", args.out.display());
    if relocations.1 > 0 {
        println!(
            "relocations that stayed in the original room: {}/{} ({:.0} %)",
            relocations.0,
            relocations.1,
            100.0 * relocations.0 as f64 / relocations.1 as f64
        );
    }
    Ok(())
}

/// `cmar episodes check`: every file's findability; fails when one is unfindable.
fn check_episodes(args: &EpisodesCheckArgs) -> Result<()> {
    let params = cmar_harness::net::load_params(&args.params)?;
    let mut files = Vec::new();
    for p in &args.paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "json"))
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    let mut unfindable = 0;
    for f in &files {
        let ep = cmar_sim::Episode::load(f)?;
        match cmar_sim::findable::check(&ep, &params) {
            Ok(found) => println!("ok {}: {} {}", f.display(), found.instance, found.how),
            Err(e) => {
                unfindable += 1;
                println!("UNFINDABLE {}: {e}", f.display());
            }
        }
    }
    println!(
        "{} of {} episodes findable",
        files.len() - unfindable,
        files.len()
    );
    if unfindable > 0 {
        anyhow::bail!("{unfindable} unfindable episodes");
    }
    Ok(())
}
