//! The crate's layers import only downwards (README "Layout"). Each top-level module of
//! `src/` has a rank; a `crate::m` path in a module may name only modules of lower rank (or
//! its own). A new top-level module must be given a rank here. Paths are read from the code
//! with comments and string literals removed, including grouped `use crate::{a::…, b::…}`.
//! Also: no source file grows past 600 lines (the layout's "small files" rule).

use std::path::{Path, PathBuf};

/// Bottom to top. Same-layer modules (the Bevy glue; the apps) still get an order, so no
/// cycle can form inside a layer either.
const LAYERS: &[&str] = &[
    "structure",  // the data: node and brick pools, addressing, f16 bricks
    "production", // producers fill bricks; the tree build
    "store",      // OME-Zarr stores: the brick producer over a store, the writer
    "reference",  // the CPU twin renders trees; the f64 oracle
    "cache",      // what stays resident; the streaming twin (uses the renderer)
    "scene",      // what to draw: scene files, built-in scenes
    "components", // the public ECS types, read by both worlds
    "render",     // the render world: GPU mirror structs, packing, the pass
    "materials",  // Bevy glue: hot-reloaded hypertexture materials
    "streaming",  // Bevy glue: the main-world streaming stages
    "plugin",     // Bevy glue: the plugins that wire it all
    "headless",   // apps: a headless GPU render
    "view",       // apps: the windowed viewer
    "example",    // apps: the examples' runner
    "bench",      // apps: speed against error
    "soak",       // apps: the long camera path with tiny pools (uses the bench's metrics)
    "importer",   // apps: `gigavoxels import` (uses the scenes' producers and the bench's metrics)
];

/// The crate root and the binary, which may import anything.
const ROOTS: &[&str] = &["lib", "main"];

const MAX_LINES: usize = 600;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("read {}: {e}", dir.display())) {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The source with comments and the contents of string and char literals blanked (newlines
/// kept, so byte offsets still give line numbers).
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |c: u8| if c == b'\n' { b'\n' } else { b' ' };
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
        } else if b[i] == b'r'
            && i + 1 < b.len()
            && (b[i + 1] == b'"' || b[i + 1] == b'#')
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            // Raw string r"…" / r#"…"#.
            let mut j = i + 1;
            while j < b.len() && b[j] == b'#' {
                j += 1;
            }
            if j < b.len() && b[j] == b'"' {
                let hashes = j - i - 1;
                let close: Vec<u8> = std::iter::once(b'"').chain(std::iter::repeat_n(b'#', hashes)).collect();
                out.extend(std::iter::repeat_n(b' ', j + 1 - i));
                i = j + 1;
                while i < b.len() && !b[i..].starts_with(&close) {
                    out.push(blank(b[i]));
                    i += 1;
                }
                out.extend(std::iter::repeat_n(b' ', close.len().min(b.len() - i)));
                i += close.len();
            } else {
                out.push(b[i]);
                i += 1;
            }
        } else if b[i] == b'"' {
            out.push(b' ');
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' && i + 1 < b.len() {
                    out.push(blank(b[i]));
                    i += 1;
                }
                out.push(blank(b[i]));
                i += 1;
            }
            out.push(b' ');
            i += 1;
        } else if b[i] == b'\'' && i + 2 < b.len() && (b[i + 2] == b'\'' || (b[i + 1] == b'\\' && b[i + 3..].contains(&b'\''))) {
            // A char literal ('x', '\n', '\''); lifetimes ('a) are left alone.
            let end = if b[i + 1] == b'\\' { i + 3 + b[i + 3..].iter().position(|&c| c == b'\'').unwrap() } else { i + 2 };
            out.extend(std::iter::repeat_n(b' ', end + 1 - i));
            i = end + 1;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).expect("blanking keeps UTF-8 boundaries: only ASCII bytes are replaced")
}

fn ident_at(s: &str) -> &str {
    let end = s.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(s.len());
    &s[..end]
}

/// Every top-level module a `crate::` path names, with the byte offset of the path.
fn crate_imports(code: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (at, _) in code.match_indices("crate::") {
        let before = code[..at].chars().next_back();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_') {
            continue; // e.g. `$crate::` or `mycrate::`
        }
        let rest = code[at + "crate::".len()..].trim_start();
        if let Some(group) = rest.strip_prefix('{') {
            // `crate::{a::x, b::{y, z}}`: the first segment of each top-level item.
            let (mut depth, mut item_start) = (0usize, true);
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && (c.is_ascii_alphanumeric() || c == '_') => {
                        found.push((at, ident_at(&group[k..]).to_string()));
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            found.push((at, ident_at(rest).to_string()));
        }
    }
    found
}

fn top_module(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).expect("under src");
    let first = rel.components().next().expect("non-empty").as_os_str().to_string_lossy().into_owned();
    first.trim_end_matches(".rs").to_string()
}

fn sources() -> (PathBuf, Vec<PathBuf>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(files.len() > 20, "found only {} files under {}", files.len(), src.display());
    (src, files)
}

#[test]
fn imports_only_go_down_the_layers() {
    let (src, files) = sources();
    let rank = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut violations = Vec::new();
    let mut edges = 0;
    for file in &files {
        let module = top_module(&src, file);
        if ROOTS.contains(&module.as_str()) {
            continue;
        }
        let Some(own) = rank(&module) else {
            violations.push(format!("{}: top-level module `{module}` has no layer in tests/layers.rs", file.display()));
            continue;
        };
        let text = std::fs::read_to_string(file).expect("read source");
        let code = code_only(&text);
        for (at, target) in crate_imports(&code) {
            if target == module || target == "self" || target.is_empty() {
                continue;
            }
            let line = code[..at].matches('\n').count() + 1;
            let rel = file.strip_prefix(src.parent().unwrap()).unwrap().display();
            match rank(&target) {
                None => violations.push(format!("{rel}:{line}: `{module}` names `crate::{target}`, which has no layer")),
                Some(t) if t > own => violations.push(format!("{rel}:{line}: `{module}` (layer {own}) imports `{target}` (layer {t}), a layer above it")),
                Some(_) => edges += 1,
            }
        }
    }
    assert!(violations.is_empty(), "{} upward import(s):\n{}", violations.len(), violations.join("\n"));
    // The scanner must see the crate's real imports, or the test proves nothing.
    assert!(edges > 200, "only {edges} cross-module imports found: the scanner is broken");
}

#[test]
fn source_files_stay_small() {
    let (_, files) = sources();
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).expect("read source").lines().count();
            (n > MAX_LINES).then(|| format!("{}: {n} lines", f.display()))
        })
        .collect();
    assert!(long.is_empty(), "files over {MAX_LINES} lines:\n{}", long.join("\n"));
}

#[test]
fn the_scanner_reads_paths_not_comments() {
    let code = code_only(
        "use crate::{a::X, b::{c, d}};\n// crate::zz\nlet s = \"crate::yy\"; let c = '\"'; crate::e::f();\n/* crate::ww */ fn f<'a>(x: &'a u8) { crate::g::h }",
    );
    let names: Vec<String> = crate_imports(&code).into_iter().map(|(_, n)| n).collect();
    assert_eq!(names, ["a", "b", "e", "g"]);
}
