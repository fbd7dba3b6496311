//! One build serves both README commands: the binary (`cargo run`, no dev-dependencies) and
//! the tests (`cargo test`, with them) must resolve every shared package to the same feature
//! set, or the test build recompiles Bevy's stack (about 16 minutes on 2 cores). Cargo.toml
//! declares in `[dependencies]` the features the dev-dependencies would add; this test fails
//! when a new dev-dependency (or an update) turns on another one, naming the package.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// `package version → feature sets` as `cargo tree` resolves them for the host, with or
/// without the dev-dependencies' edges (a package built both for build scripts and for the
/// target may have two sets).
fn resolved(with_dev: bool) -> BTreeMap<String, BTreeSet<String>> {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args(["tree", "--offline", "--locked", "--prefix", "none", "--format", "{p}|{f}"]);
    if !with_dev {
        cmd.args(["--edges", "no-dev"]);
    }
    let out = cmd.output().expect("run cargo tree");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    let mut map = BTreeMap::new();
    for line in String::from_utf8(out.stdout).expect("utf-8").lines() {
        let Some((pkg, features)) = line.split_once('|') else { continue };
        // "name vX.Y.Z (source) (*)": name and version identify the compiled unit.
        let key = pkg.split_whitespace().take(2).collect::<Vec<_>>().join(" ");
        // A repeated subtree ends with " (*)" after the features.
        let features = features.trim().trim_end_matches("(*)").trim().to_string();
        map.entry(key).or_insert_with(BTreeSet::new).insert(features);
    }
    map
}

#[test]
fn binary_and_tests_resolve_the_same_features() {
    let (bin, tests) = (resolved(false), resolved(true));
    assert!(bin.len() > 200 && bin.contains_key("bevy v0.19.1"), "cargo tree listed {} packages: not the crate's tree", bin.len());
    let drift: Vec<String> =
        bin.iter().filter_map(|(pkg, f)| tests.get(pkg).filter(|g| *g != f).map(|g| format!("{pkg}: binary {f:?} vs tests {g:?}"))).collect();
    assert!(drift.is_empty(), "declare these features in [dependencies] too:\n{}", drift.join("\n"));
}
