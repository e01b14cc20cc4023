//! The crate's modules import only downward: no cycles among `src/` modules, and no module
//! imports from a layer above its own (or from a sibling area of its layer). Reads `src/**/*.rs`
//! as text: `use` trees and inline `crate::` / `super::` / `self::` paths, comments and strings
//! left out, re-exports followed to the module that defines the item.
//!
//! A module is a file (`src/a/b.rs` and `src/a/b/mod.rs` are `a::b`). A module may use its own
//! descendants freely (`mod.rs` re-exports and plugins); every other edge counts.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Module paths under `src/`, lowest layer first; a module belongs to the longest entry that is
/// it or an ancestor. Entries of one layer are siblings: they may not import each other (the
/// method and the reference). The crate root (`lib.rs`, the plugin group) is above all and
/// imported by none.
const LAYERS: &[&[&str]] = &[
    &["settings", "metrics", "shaders"],
    &["scene"],
    &["lighting"],
    &["ray_query"],
    &["render"],
    &["gi", "reference"],
];

type Module = Vec<String>;

fn name(m: &Module) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

/// Comments, string and char literals blanked (newlines kept), lifetimes kept.
fn strip(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    while i < c.len() {
        if c[i] == '/' && c.get(i + 1) == Some(&'/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                    continue;
                }
                if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                    continue;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == 'r'
            && (c.get(i + 1) == Some(&'"') || c.get(i + 1) == Some(&'#'))
            && (i == 0 || !(c[i - 1].is_alphanumeric() || c[i - 1] == '_'))
        {
            // Raw string r"..", r#".."#.
            let mut j = i + 1;
            let mut hashes = 0;
            while c.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if c.get(j) != Some(&'"') {
                out.push(c[i]);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (0..hashes).all(|k| c.get(j + 1 + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                blank(&mut out, c[j]);
                j += 1;
            }
            i = j;
        } else if c[i] == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if i < c.len() {
                    blank(&mut out, c[i]);
                }
                i += 1;
            }
            i += 1;
        } else if c[i] == '\'' {
            // Char literal ('x', '\n', '\u{..}') or lifetime ('a).
            if c.get(i + 1) == Some(&'\\') {
                let mut j = i + 2;
                while j < c.len() && c[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
            } else {
                out.push(c[i]);
                i += 1;
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

fn is_ident(ch: char) -> bool {
    ch.is_alphanumeric() || ch == '_'
}

/// Byte ranges of inline `mod name { .. }` blocks (their bodies), with the name.
fn inline_modules(s: &str) -> Vec<(usize, usize, String)> {
    let b = s.as_bytes();
    let mut found = Vec::new();
    let mut i = 0;
    while let Some(p) = s[i..].find("mod ") {
        let at = i + p;
        i = at + 4;
        if at > 0 && is_ident(b[at - 1] as char) {
            continue;
        }
        let rest = &s[at + 4..];
        let ident: String = rest
            .trim_start()
            .chars()
            .take_while(|&c| is_ident(c))
            .collect();
        let after = rest.trim_start()[ident.len()..].trim_start();
        if ident.is_empty() || !after.starts_with('{') {
            continue;
        }
        let open = s.len() - after.len();
        let mut depth = 0;
        for (k, ch) in s[open..].char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        found.push((open, open + k, ident.clone()));
                        break;
                    }
                }
                _ => {}
            }
        }
    }
    found
}

/// Expands a use tree (`a::{b, c::{d as e, self}}`) into paths, renames dropped.
fn expand(tree: &str) -> Vec<String> {
    let tree: String = tree.split_whitespace().collect::<Vec<_>>().join(" ");
    fn go(prefix: &str, t: &str, out: &mut Vec<String>) {
        let t = t.trim();
        if let Some(open) = t.find('{') {
            let head = t[..open].trim().trim_end_matches("::");
            let body = &t[open + 1..t.rfind('}').unwrap()];
            let prefix = join(prefix, head);
            let mut depth = 0;
            let mut start = 0;
            for (k, ch) in body.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        go(&prefix, &body[start..k], out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            go(&prefix, &body[start..], out);
        } else if !t.is_empty() {
            let t = t.split(" as ").next().unwrap().trim();
            let t = if t == "self" {
                ""
            } else {
                t.trim_end_matches("::self")
            };
            out.push(join(prefix, t));
        }
    }
    fn join(a: &str, b: &str) -> String {
        match (a.is_empty(), b.is_empty()) {
            (true, _) => b.into(),
            (_, true) => a.into(),
            _ => format!("{a}::{b}"),
        }
    }
    let mut out = Vec::new();
    go("", &tree, &mut out);
    out
}

struct File {
    module: Module,
    /// (path as written, inline-module nesting at that point, is a `pub use`).
    paths: Vec<(String, Vec<String>, bool)>,
}

fn rs_files(src: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out)
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p)
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    files.sort();
    files
}

fn read_src(src: &Path) -> Vec<File> {
    rs_files(src)
        .iter()
        .map(|f| {
            let rel = f.strip_prefix(src).unwrap().with_extension("");
            let mut module: Module = rel
                .iter()
                .map(|s| s.to_string_lossy().into_owned())
                .collect();
            if module.last().is_some_and(|l| l == "mod" || l == "lib") {
                module.pop();
            }
            let text = strip(&std::fs::read_to_string(f).unwrap());
            let inline = inline_modules(&text);
            let nesting = |at: usize| -> Vec<String> {
                inline
                    .iter()
                    .filter(|(a, b, _)| *a < at && at < *b)
                    .map(|(_, _, n)| n.clone())
                    .collect()
            };
            let mut paths = Vec::new();
            let mut in_use = Vec::new();
            // `use` items.
            let mut i = 0;
            while let Some(p) = text[i..].find("use ") {
                let at = i + p;
                i = at + 4;
                if at > 0 && is_ident(text.as_bytes()[at - 1] as char) {
                    continue;
                }
                let Some(end) = text[at..].find(';') else {
                    break;
                };
                let before = text[..at].trim_end();
                let public =
                    before.ends_with("pub") || before.ends_with(')') && before.contains("pub(");
                for path in expand(&text[at + 4..at + end]) {
                    paths.push((path, nesting(at), public));
                }
                in_use.push((at, at + end));
            }
            // Inline paths outside `use` items.
            for key in ["crate::", "super::", "self::"] {
                let mut i = 0;
                while let Some(p) = text[i..].find(key) {
                    let at = i + p;
                    i = at + key.len();
                    let prev = text[..at].chars().last();
                    if prev.is_some_and(|c| is_ident(c) || c == '$' || c == ':') {
                        continue;
                    }
                    if in_use.iter().any(|&(a, b)| a <= at && at < b) {
                        continue;
                    }
                    let path: String = text[at..]
                        .chars()
                        .take_while(|&c| is_ident(c) || c == ':')
                        .collect();
                    paths.push((path.trim_end_matches(':').to_string(), nesting(at), false));
                }
            }
            File { module, paths }
        })
        .collect()
}

struct Graph {
    modules: BTreeSet<Module>,
    /// Module → item name → absolute path it re-exports.
    reexports: BTreeMap<Module, BTreeMap<String, Vec<String>>>,
}

impl Graph {
    /// Absolute segments of `path` written in `file` (inside inline modules `nest`), or `None`
    /// for an external crate.
    fn absolute(&self, file: &Module, nest: &[String], path: &str) -> Option<Vec<String>> {
        let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
        let first = *segs.first()?;
        let mut base: Vec<String> = file.iter().chain(nest).cloned().collect();
        let rest = match first {
            "crate" => {
                base.clear();
                &segs[1..]
            }
            "self" => &segs[1..],
            "super" => {
                let supers = segs.iter().take_while(|s| **s == "super").count();
                for _ in 0..supers {
                    base.pop();
                }
                &segs[supers..]
            }
            child => {
                let mut m = file.clone();
                m.push(child.to_string());
                if !self.modules.contains(&m) {
                    return None;
                }
                base = file.clone();
                &segs[..]
            }
        };
        // Inline modules (`mod tests`) are not files: resolve from the file's module.
        base.truncate(file.len());
        Some(
            base.into_iter()
                .chain(rest.iter().map(|s| s.to_string()))
                .collect(),
        )
    }

    /// The module that defines what `abs` names, following re-exports.
    fn resolve(&self, abs: &[String], depth: usize) -> Module {
        let mut m: Module = Vec::new();
        let mut k = 0;
        while k < abs.len() {
            let mut next = m.clone();
            next.push(abs[k].clone());
            if !self.modules.contains(&next) {
                break;
            }
            m = next;
            k += 1;
        }
        if k < abs.len()
            && depth < 8
            && let Some(target) = self.reexports.get(&m).and_then(|r| r.get(&abs[k]))
        {
            let mut t = target.clone();
            t.extend(abs[k + 1..].iter().cloned());
            return self.resolve(&t, depth + 1);
        }
        m
    }
}

/// Module → modules it imports (own descendants and itself left out).
fn edges(src: &Path) -> BTreeMap<Module, BTreeSet<Module>> {
    let files = read_src(src);
    let mut g = Graph {
        modules: files.iter().map(|f| f.module.clone()).collect(),
        reexports: BTreeMap::new(),
    };
    for f in &files {
        for (path, nest, public) in &f.paths {
            if !*public || !nest.is_empty() {
                continue;
            }
            if let Some(abs) = g.absolute(&f.module, nest, path) {
                let item = abs.last().cloned().unwrap_or_default();
                g.reexports
                    .entry(f.module.clone())
                    .or_default()
                    .insert(item, abs);
            }
        }
    }
    let mut out: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for f in &files {
        let to = out.entry(f.module.clone()).or_default();
        for (path, nest, _) in &f.paths {
            let Some(abs) = g.absolute(&f.module, nest, path) else {
                continue;
            };
            let target = g.resolve(&abs, 0);
            if !target.starts_with(&f.module) {
                to.insert(target);
            }
        }
    }
    out
}

/// The layer of `m` and the LAYERS entry it falls under: the longest entry that is `m` or one
/// of its ancestors (`"render"` covers `render::pass`; `"scene::layout"` would override it).
fn level(m: &Module) -> Option<(usize, &'static str)> {
    let path = name(m);
    LAYERS
        .iter()
        .enumerate()
        .flat_map(|(l, entries)| entries.iter().map(move |e| (l, *e)))
        .filter(|(_, e)| path == *e || path.starts_with(&format!("{e}::")))
        .max_by_key(|(_, e)| e.len())
}

/// Strongly connected components with more than one module (Tarjan).
fn cycles(g: &BTreeMap<Module, BTreeSet<Module>>) -> Vec<Vec<Module>> {
    struct T<'a> {
        g: &'a BTreeMap<Module, BTreeSet<Module>>,
        index: BTreeMap<&'a Module, (usize, usize)>,
        stack: Vec<&'a Module>,
        on: BTreeSet<&'a Module>,
        n: usize,
        out: Vec<Vec<Module>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a Module) {
        t.index.insert(v, (t.n, t.n));
        t.n += 1;
        t.stack.push(v);
        t.on.insert(v);
        for w in t.g.get(v).into_iter().flatten() {
            let Some((w, _)) = t.g.get_key_value(w) else {
                continue;
            };
            if !t.index.contains_key(w) {
                visit(t, w);
                let low = t.index[w].1.min(t.index[v].1);
                t.index.get_mut(v).unwrap().1 = low;
            } else if t.on.contains(w) {
                let low = t.index[w].0.min(t.index[v].1);
                t.index.get_mut(v).unwrap().1 = low;
            }
        }
        if t.index[v].0 == t.index[v].1 {
            let mut scc = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
                t.on.remove(w);
                scc.push(w.clone());
                if w == v {
                    break;
                }
            }
            if scc.len() > 1 {
                scc.sort();
                t.out.push(scc);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        n: 0,
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn src_dir() -> PathBuf {
    match std::env::var("LAYERS_SRC") {
        Ok(s) => s.into(),
        Err(_) => Path::new(option_env!("CARGO_MANIFEST_DIR").unwrap_or(".")).join("src"),
    }
}

/// Every layering error in the crate whose sources are in `src`.
fn layer_errors(src: &Path) -> Vec<String> {
    let g = edges(src);
    let mut errors = Vec::new();
    for (from, tos) in &g {
        if std::env::var("LAYERS_PRINT").is_ok() {
            println!(
                "{:<24} -> {}",
                name(from),
                tos.iter().map(name).collect::<Vec<_>>().join(", ")
            );
        }
        if from.is_empty() {
            continue;
        }
        let Some((lf, af)) = level(from) else {
            errors.push(format!(
                "{}: in no layer: add it to LAYERS in tests/layers.rs",
                name(from)
            ));
            continue;
        };
        for to in tos {
            if to.is_empty() {
                errors.push(format!(
                    "{} imports from the crate root: import from the defining module",
                    name(from)
                ));
                continue;
            }
            let Some((lt, at)) = level(to) else { continue };
            if af == at {
                continue;
            }
            if lt > lf {
                errors.push(format!(
                    "{} imports {} from a layer above ({at} over {af})",
                    name(from),
                    name(to)
                ));
            } else if lt == lf {
                errors.push(format!(
                    "{} imports {}: {af} and {at} are siblings in one layer",
                    name(from),
                    name(to)
                ));
            }
        }
    }
    for scc in cycles(&g) {
        errors.push(format!(
            "import cycle: {}",
            scc.iter().map(name).collect::<Vec<_>>().join(", ")
        ));
    }
    errors
}

#[test]
fn src_imports_point_down() {
    let errors = layer_errors(&src_dir());
    assert!(errors.is_empty(), "\n{}\n", errors.join("\n"));
}

/// The check fails where it should: a copy of a layered tree with a cycle put in (`scene`
/// importing `render` and back) and an upward import (`settings` importing `gi`), and the method
/// importing the reference.
#[test]
fn a_deliberate_cycle_and_upward_import_are_caught() {
    let dir = std::env::temp_dir().join(format!("traced_gi_layers_{}", std::process::id()));
    let files = [
        (
            "lib.rs",
            "pub mod settings; pub mod scene; pub mod render; pub mod gi; pub mod reference;",
        ),
        ("settings.rs", "use crate::gi::Pass;\npub struct TracedGi;"),
        (
            "scene/mod.rs",
            "pub mod bvh;\nuse crate::render::View;\npub struct Tracked;",
        ),
        (
            "scene/bvh.rs",
            "use crate::settings::TracedGi;\npub struct Bvh;",
        ),
        (
            "render/mod.rs",
            "use crate::scene::Tracked;\npub struct View;",
        ),
        (
            "gi/mod.rs",
            "use crate::{render::View, reference::Reference};\npub struct Pass;",
        ),
        (
            "reference/mod.rs",
            "use super::render::View;\npub struct Reference;",
        ),
    ];
    for (path, text) in files {
        let path = dir.join(path);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }
    let errors = layer_errors(&dir).join("\n");
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(errors.contains("import cycle: render, scene"), "{errors}");
    assert!(
        errors.contains("settings imports gi from a layer above"),
        "{errors}"
    );
    assert!(
        errors.contains("gi imports reference: gi and reference are siblings"),
        "{errors}"
    );
    assert!(
        !errors.contains("scene::bvh imports"),
        "downward is fine: {errors}"
    );
}

#[test]
fn parser_reads_use_trees_and_relative_paths() {
    assert_eq!(
        expand("crate::{a::B, c::{self, d::E as F}, g::*}"),
        ["crate::a::B", "crate::c", "crate::c::d::E", "crate::g::*"]
    );
    let s = strip("let s = \"crate::x\"; // crate::y\nlet c = '\"'; fn f<'a>() {} crate::z::W");
    assert!(
        !s.contains("crate::x")
            && !s.contains("crate::y")
            && s.contains("crate::z::W")
            && s.contains("<'a>")
    );
    let m = inline_modules(&strip(
        "mod a; #[cfg(test)] mod tests { use super::*; fn f() { {} } }",
    ));
    assert_eq!(m.len(), 1);
    assert_eq!(m[0].2, "tests");
}

/// Asset paths climb out of `src/` once at most (`"../shaders/.."`): WGSL is named from files
/// directly in `src/` (`src/shaders.rs`).
#[test]
fn asset_paths_climb_once() {
    let mut bad = Vec::new();
    for f in rs_files(&src_dir()) {
        let text = std::fs::read_to_string(&f).unwrap();
        for (n, line) in text.lines().enumerate() {
            if line.contains("\"../../") {
                bad.push(format!("{}:{}: {}", f.display(), n + 1, line.trim()));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "name WGSL files in src/shaders.rs only:\n{}",
        bad.join("\n")
    );
}

/// `shaders/` mirrors `src/`: `shaders/a/b.wgsl` lies beside `src/a/`, `shaders/x.wgsl` beside
/// `src/x.rs` or `src/x/`.
#[test]
fn shaders_mirror_src() {
    let src = src_dir();
    let shaders = src.parent().unwrap().join("shaders");
    let mut bad = Vec::new();
    let mut stack = vec![shaders.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if p.extension().is_none_or(|e| e != "wgsl") {
                continue;
            }
            let rel = p.strip_prefix(&shaders).unwrap().with_extension("");
            let ok = match rel.parent().filter(|d| !d.as_os_str().is_empty()) {
                Some(dir) => src.join(dir).is_dir(),
                None => src.join(&rel).with_extension("rs").is_file() || src.join(&rel).is_dir(),
            };
            if !ok {
                bad.push(p.display().to_string());
            }
        }
    }
    assert!(
        bad.is_empty(),
        "no src/ folder or file for:\n{}",
        bad.join("\n")
    );
}
