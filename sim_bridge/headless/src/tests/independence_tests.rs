//! The world's placement model must not come from the reasoner's commonsense table:
//! nothing in this crate (sources, data it embeds, manifest) may name that table or
//! depend on a crate that holds it.

use std::path::{Path, PathBuf};

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

#[test]
fn the_sim_crate_has_no_path_to_the_reasoners_table() {
    // Built at run time so that this file itself does not contain the name.
    let needle = ["house", "keep"].concat();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut all = Vec::new();
    files(&root.join("src"), &mut all);
    all.push(root.join("Cargo.toml"));
    assert!(all.len() > 10, "found the sources: {}", all.len());
    for f in &all {
        let text = std::fs::read_to_string(f)
            .unwrap_or_default()
            .to_lowercase();
        assert!(
            !text.contains(&needle),
            "{} mentions the reasoner's table",
            f.display()
        );
    }
    // The data this crate embeds: ProcTHOR's tables only.
    for embedded in [
        crate::placement::RECEPTACLES_JSON,
        crate::placement::ANNOTATIONS_JSON,
        crate::placement::SIZES_JSON,
    ] {
        assert!(!embedded.to_lowercase().contains(&needle));
    }
    // No dependency on the crates that own commonsense.
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap_or_default();
    for dep in ["cmar-commonsense", "cmar-reasoning"] {
        assert!(!manifest.contains(dep), "cmar-sim depends on {dep}");
    }
}
