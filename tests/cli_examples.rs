//! Every `cmar` subcommand's `--help` ends with a one-line example, and every example, as
//! well as every `cmar ...` command in the README, parses as written (`CMAR_PARSE_ONLY`
//! stops the binary right after parsing, so nothing runs).

mod common;

use std::process::Command;

use common::repo;

fn cmar(args: &[&str], parse_only: bool) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cmar"));
    c.current_dir(repo()).args(args);
    if parse_only {
        c.env("CMAR_PARSE_ONLY", "1");
    }
    c.output().expect("cmar runs")
}

/// The subcommands a help text lists under `Commands:`.
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect()
}

/// Splits a command line on spaces, keeping double-quoted words whole.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ' ' if !quoted => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            _ => cur.push(ch),
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn parses(line: &str) -> Result<(), String> {
    let w = words(line.trim_start_matches("cmar "));
    let args: Vec<&str> = w.iter().map(String::as_str).collect();
    let out = cmar(&args, true);
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`{line}` does not parse: {}",
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

#[test]
fn every_subcommand_has_an_example_that_parses() {
    let mut stack = vec![Vec::<String>::new()];
    let mut leaves = 0;
    while let Some(path) = stack.pop() {
        let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
        args.push("--help");
        let out = cmar(&args, false);
        assert!(out.status.success(), "cmar {args:?}");
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        let subs = subcommands(&help);
        if !path.is_empty() {
            let example = help
                .lines()
                .find_map(|l| l.strip_prefix("Example: "))
                .unwrap_or_else(|| panic!("`cmar {}` has no example: {help}", path.join(" ")));
            assert!(
                example.starts_with(&format!("cmar {}", path.join(" "))),
                "`cmar {}`'s example is of another command: {example}",
                path.join(" ")
            );
            parses(example).unwrap();
        }
        if subs.is_empty() {
            leaves += 1;
        }
        for s in subs {
            let mut p = path.clone();
            p.push(s);
            stack.push(p);
        }
    }
    assert!(leaves >= 20, "only {leaves} leaf subcommands found");
}

#[test]
fn every_cmar_command_in_the_readme_parses() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let mut checked = 0;
    let mut in_block = false;
    for line in readme.lines() {
        if line.trim_start().starts_with("```") {
            in_block = !in_block;
            continue;
        }
        let l = line.trim().trim_start_matches("$ ");
        // Commands in code blocks, and in backticks in the prose.
        let block = in_block.then(|| (l.to_string(), true));
        let spans = l
            .split('`')
            .skip(1)
            .step_by(2)
            .map(|s| (s.to_string(), false));
        for (cmd, whole) in block.into_iter().chain(spans) {
            let cmd = cmd.split(" #").next().unwrap_or("").trim().to_string();
            let Some(rest) = cmd.strip_prefix("cmar ") else {
                continue;
            };
            // Placeholders (`cmar bench transport|map|...`, `ARGS`) are not commands.
            if rest.contains('|') || rest.contains("ARGS") || rest.contains('<') {
                continue;
            }
            // A code block's line is a whole command; a span in the prose may name just a
            // subcommand (`cmar episodes gen`), whose words and flags must still exist.
            let cmd = if whole { cmd } else { format!("{cmd} --help") };
            parses(&cmd).unwrap();
            checked += 1;
        }
    }
    assert!(checked >= 5, "only {checked} README commands found");
}
