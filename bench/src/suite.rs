//! The episode suite of a benchmark run: seeded IOS / NTS / TR episodes drawn from the
//! houses by `cmar_sim::suites`, the same for every method.

use anyhow::{bail, Result};
use cmar_node::Params;
use cmar_sim::placement::PlacementModel;
use cmar_sim::suites::{self, SuiteError};
use cmar_sim::{Episode, Scene, Task};

pub struct SuiteEpisode {
    pub house: String,
    pub label: String,
    pub level: Option<u8>,
    pub episode: Episode,
}

/// Seed of the `attempt`-th draw for house `h`: distinct per house, run seed and draw.
fn draw_seed(seed: u64, h: usize, attempt: u64) -> u64 {
    seed.wrapping_mul(1_000_003)
        .wrapping_add((h as u64).wrapping_mul(10_007))
        .wrapping_add(attempt)
}

/// `per_house` episodes of `task` in `house` (index `h` of its set). A seed with no valid
/// episode (no target passes the rejection rules) is skipped and the next is drawn.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    house: &Scene,
    h: usize,
    task: Task,
    level: u8,
    per_house: usize,
    seed: u64,
    model: &PlacementModel,
    params: &Params,
) -> Result<Vec<Episode>> {
    let mut out = Vec::with_capacity(per_house);
    let mut attempt = 0u64;
    while out.len() < per_house && attempt < 4 * per_house as u64 + 20 {
        attempt += 1;
        match suites::episode(
            house,
            task,
            level,
            draw_seed(seed, h, attempt),
            model,
            params,
        ) {
            Ok(ep) => out.push(ep),
            Err(SuiteError::NoEpisode { .. }) => continue,
            Err(e) => return Err(e.into()),
        }
    }
    if out.len() < per_house {
        bail!(
            "{}: only {} of {per_house} {task:?} episodes could be drawn",
            house.name,
            out.len()
        );
    }
    Ok(out)
}

/// Every house's episodes, per level (IOS has one pass without a level).
pub fn suite(
    houses: &[Scene],
    task: Task,
    levels: &[u8],
    per_house: usize,
    seed: u64,
    params: &Params,
) -> Result<Vec<SuiteEpisode>> {
    let model = PlacementModel::procthor()?;
    let levels: Vec<Option<u8>> = if task == Task::Ios {
        vec![None]
    } else {
        levels.iter().map(|&l| Some(l)).collect()
    };
    let mut out = Vec::new();
    for level in levels {
        for (h, house) in houses.iter().enumerate() {
            let episodes = draw(
                house,
                h,
                task,
                level.unwrap_or(1),
                per_house,
                seed,
                &model,
                params,
            )?;
            for (k, episode) in episodes.into_iter().enumerate() {
                let lv = level.map(|l| format!(" L{l}")).unwrap_or_default();
                out.push(SuiteEpisode {
                    house: house.name.clone(),
                    label: format!(
                        "{}{lv} #{k} ({}, seed {})",
                        house.name, episode.target, episode.seed
                    ),
                    level,
                    episode,
                });
            }
        }
    }
    Ok(out)
}

/// TR: whether the relocation stayed in the target's original room.
pub fn relocation_stayed_in_room(ep: &Episode) -> Option<bool> {
    (ep.task == Task::Tr)
        .then_some(ep.change.as_ref())
        .flatten()
        .map(|c| c.same_room())
}
