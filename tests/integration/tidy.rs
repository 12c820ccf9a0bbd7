//! The architecture, held by a test. [`LAYERS`] is the layering, one row per top-level module;
//! `ARCHITECTURE.md` must name every file under `src/` and no file that is not there.
//!
//! The sources are lexed, not grepped: comments (doc comments and nested block comments too),
//! string, raw-string, byte-string and char literals are dropped before anything is looked at,
//! so a comment or a string naming a module never counts and a path split over lines still
//! does. Every path into the crate — `use` trees of any shape and inline paths — is resolved
//! from the file's own module (`super::`, `self::`, inline `mod` blocks) to the top-level module
//! it lands in; in the binary (`src/main.rs`, `src/cli.rs`) the library is `riccati_pnt::`.
//! Every violation is reported at once, as `file:line: reference — rule`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

// ---------------------------------------------------------------------------------------------
// The rules.
// ---------------------------------------------------------------------------------------------

/// One row of the layering: a top-level module, what it may reach, what it may name.
struct Layer {
    /// `src/<module>.rs` or `src/<module>/`; `lib` is `src/lib.rs`, `main` and `cli` the binary.
    module: &'static str,
    /// The other crate modules it may use (itself always).
    may_use: &'static [&'static str],
    kind: Kind,
}

/// What a module may name besides crate modules.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    /// The math core: no I/O, no clock, no serde, async, HTTP, logging or printing
    /// ([`CORE_FORBIDDEN_PATHS`], [`CORE_FORBIDDEN_NAMES`], [`CORE_FORBIDDEN_MACROS`]).
    Core,
    /// The JSON contract: the one place `#[derive(Serialize, Deserialize)]`; no tokio / axum.
    Contract,
    /// Anything but tokio / axum ([`ASYNC_HTTP`]) and serde derives.
    Plain,
    /// May also name tokio / axum; no serde derives.
    Async,
}

use Kind::{Async, Contract, Core, Plain};

const fn layer(module: &'static str, may_use: &'static [&'static str], kind: Kind) -> Layer {
    Layer { module, may_use, kind }
}

/// Every module of the library, and of the library and the binary together.
const LIBRARY: &[&str] = &[
    "persist",
    "geodesy",
    "observer",
    "observability",
    "sim",
    "wire",
    "gnss",
    "reproduce",
    "session",
    "store",
    "server",
];
#[rustfmt::skip]
const EVERYTHING: &[&str] = &[
    "persist", "geodesy", "observer", "observability", "sim", "wire", "gnss", "reproduce", "session",
    "store", "server", "lib", "main", "cli",
];
/// The binary's modules: no library module may use them.
const BINARY: &[&str] = &["main", "cli"];

/// The layering. Dependencies point inward: a module uses only itself and its `may_use`.
#[rustfmt::skip]
const LAYERS: &[Layer] = &[
    //     module           may use, besides itself                                           kind
    // The math core, innermost first: each uses only the core modules before it.
    // Bit-exact snapshots of state (bytes in memory; every layer that keeps state may use it).
    layer("persist",       &[],                                                              Core),
    layer("geodesy",       &["persist"],                                                     Core),
    layer("observer",      &["persist", "geodesy"],                                          Core),
    layer("observability", &["persist", "geodesy", "observer"],                              Core),
    layer("sim",           &["persist", "geodesy", "observer", "observability"],             Core),
    // The JSON contract: types and decoding only.
    layer("wire",          &[],                                                              Contract),
    // Around the core.
    layer("gnss",          &["persist", "geodesy", "observer", "observability", "sim", "wire"], Plain),
    layer("reproduce",     &["geodesy", "observer", "observability", "sim"],                 Plain),
    layer("session",       &["persist", "geodesy", "observer", "observability", "sim", "wire", "gnss"], Plain),
    // Durable sessions: strings and numbers in a database, knowing nothing of the crate.
    layer("store",         &[],                                                              Plain),
    // The service: no linear algebra of its own, so not the core directly.
    layer("server",        &["persist", "session", "wire", "gnss", "store"],                 Async),
    // The crate root only declares the modules; the binary may use everything.
    layer("lib",           LIBRARY,                                                          Plain),
    layer("main",          EVERYTHING,                                                       Async),
    layer("cli",           EVERYTHING,                                                       Async),
];

/// Paths the math core may not name (as a path prefix, also inside `use std::{fs, io}`).
const CORE_FORBIDDEN_PATHS: &[&str] = &["std::fs", "std::net", "std::io", "std::env", "std::process", "std::thread"];
/// Identifiers the math core may not name (whole tokens: the clock, serde, async, HTTP, logging).
const CORE_FORBIDDEN_NAMES: &[&str] = &[
    "SystemTime",
    "Instant",
    "tokio",
    "tokio_util",
    "tokio_tungstenite",
    "futures_util",
    "axum",
    "serde",
    "serde_json",
    "serde_path_to_error",
    "tracing",
    "tracing_subscriber",
];
/// Macros the math core may not call.
const CORE_FORBIDDEN_MACROS: &[&str] = &["println", "eprintln", "print", "eprint", "dbg"];
/// The async runtime and the HTTP stack: only in modules of kind `Async`.
const ASYNC_HTTP: &[&str] = &["tokio", "tokio_util", "tokio_tungstenite", "axum"];

/// What a violation breaks, in the order the report lists them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Rule {
    Parse,
    Layering,
    CorePurity,
    AsyncHttp,
    SerdeDerive,
    MapMissing,
    MapStale,
}

impl Rule {
    fn title(self) -> &'static str {
        match self {
            Rule::Parse => "source the tidy lexer cannot read",
            Rule::Layering => "layering (LAYERS: a module uses only itself and its `may_use`)",
            Rule::CorePurity => "the math core names I/O, the clock, serde, async, HTTP, logging or printing",
            Rule::AsyncHttp => "tokio / axum outside src/server and the binary",
            Rule::SerdeDerive => "serde derives outside src/wire",
            Rule::MapMissing => "files under src/ that ARCHITECTURE.md does not name",
            Rule::MapStale => "`.rs` files ARCHITECTURE.md names that do not exist (a stale map)",
        }
    }
}

/// One broken rule: where (`src/...` or `ARCHITECTURE.md`, line 0 for a whole file) and what.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Violation {
    rule: Rule,
    file: String,
    line: usize,
    message: String,
}

// ---------------------------------------------------------------------------------------------
// The lexer: tokens without comments, literals reduced to a placeholder.
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    PathSep,
    Punct(char),
    /// A string, char or number literal, or a lifetime: never looked into.
    Lit,
}

#[derive(Clone, Debug)]
struct Token {
    tok: Tok,
    line: usize,
}

fn is_ident_start(c: char) -> bool {
    c.is_alphabetic() || c == '_'
}

fn is_ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The index after the string literal whose opening quote is at `i`.
fn after_string(c: &[char], mut i: usize, line: &mut usize) -> Result<usize, String> {
    let start = *line;
    i += 1;
    while i < c.len() {
        match c[i] {
            '\\' => {
                if c.get(i + 1) == Some(&'\n') {
                    *line += 1;
                }
                i += 2;
            }
            '"' => return Ok(i + 1),
            '\n' => {
                *line += 1;
                i += 1;
            }
            _ => i += 1,
        }
    }
    Err(format!("line {start}: unterminated string literal"))
}

/// The index after the raw string whose `#`s (or quote, if none) start at `i`.
fn after_raw_string(c: &[char], i: usize, line: &mut usize) -> Result<usize, String> {
    let start = *line;
    let hashes = c[i..].iter().take_while(|&&x| x == '#').count();
    let mut k = i + hashes + 1;
    while k < c.len() {
        if c[k] == '"' && c.len() >= k + 1 + hashes && c[k + 1..k + 1 + hashes].iter().all(|&x| x == '#') {
            return Ok(k + 1 + hashes);
        }
        if c[k] == '\n' {
            *line += 1;
        }
        k += 1;
    }
    Err(format!("line {start}: unterminated raw string literal"))
}

/// The index after the char literal or lifetime whose quote is at `i`.
fn after_char_or_lifetime(c: &[char], i: usize) -> usize {
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    if at(i + 1) == '\\' {
        let mut k = i + 3;
        while k < c.len() && c[k] != '\'' && c[k] != '\n' {
            k += 1;
        }
        return k + 1;
    }
    if at(i + 2) == '\'' {
        return i + 3;
    }
    let mut k = i + 1;
    while k < c.len() && is_ident_char(c[k]) {
        k += 1;
    }
    k
}

fn lex(text: &str) -> Result<Vec<Token>, String> {
    let c: Vec<char> = text.chars().collect();
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    let mut out = Vec::new();
    let mut line = 1;
    let mut i = 0;
    while i < c.len() {
        let (ch, start) = (c[i], line);
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0usize;
            loop {
                if i >= c.len() {
                    return Err(format!("line {start}: unterminated block comment"));
                }
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if c[i] == '\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
        } else if ch == '"' {
            i = after_string(&c, i, &mut line)?;
            out.push(Token { tok: Tok::Lit, line: start });
        } else if ch == '\'' {
            i = after_char_or_lifetime(&c, i);
            out.push(Token { tok: Tok::Lit, line: start });
        } else if is_ident_start(ch) {
            // Literals with a prefix (b"", c"", b'', r"", r#""#, br"", cr#""#) and raw identifiers.
            let after_prefix = if matches!(ch, 'b' | 'c') { i + 1 } else { i };
            let raw = at(after_prefix) == 'r';
            let q = if raw { after_prefix + 1 } else { after_prefix };
            let hashes = c.get(q..).unwrap_or(&[]).iter().take_while(|&&x| x == '#').count();
            if raw && at(q + hashes) == '"' {
                i = after_raw_string(&c, q, &mut line)?;
                out.push(Token { tok: Tok::Lit, line: start });
            } else if !raw && q > i && at(q) == '"' {
                i = after_string(&c, q, &mut line)?;
                out.push(Token { tok: Tok::Lit, line: start });
            } else if ch == 'b' && q == i + 1 && at(q) == '\'' {
                i = after_char_or_lifetime(&c, q);
                out.push(Token { tok: Tok::Lit, line: start });
            } else {
                let from = if ch == 'r' && at(i + 1) == '#' && is_ident_start(at(i + 2)) { i + 2 } else { i };
                let mut k = from;
                while k < c.len() && is_ident_char(c[k]) {
                    k += 1;
                }
                out.push(Token { tok: Tok::Ident(c[from..k].iter().collect()), line: start });
                i = k;
            }
        } else if ch.is_ascii_digit() {
            while i < c.len() && (is_ident_char(c[i]) || (c[i] == '.' && at(i + 1).is_ascii_digit())) {
                i += 1;
            }
            out.push(Token { tok: Tok::Lit, line: start });
        } else if ch == ':' && at(i + 1) == ':' {
            out.push(Token { tok: Tok::PathSep, line: start });
            i += 2;
        } else {
            out.push(Token { tok: Tok::Punct(ch), line: start });
            i += 1;
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// The scanner: paths, module declarations, identifiers and derives of one file.
// ---------------------------------------------------------------------------------------------

/// A path as written, each segment with its line; `"::"` first for a leading `::`.
#[derive(Clone, Debug)]
struct RawPath {
    segs: Vec<(String, usize)>,
    /// The inline `mod` blocks around it, outermost first.
    inline: Vec<String>,
    /// From a `use` tree (not a glob): the name it binds (`as`, or its last segment).
    binds: Option<String>,
    glob: bool,
}

impl RawPath {
    fn written(&self) -> String {
        let names: Vec<&str> = self.segs.iter().map(|(s, _)| s.as_str()).filter(|s| *s != "::").collect();
        let lead = if self.segs.first().is_some_and(|(s, _)| s == "::") { "::" } else { "" };
        format!("{lead}{}{}", names.join("::"), if self.glob { "::*" } else { "" })
    }

    fn line(&self) -> usize {
        self.segs.last().map_or(0, |(_, l)| *l)
    }
}

/// What one file contains, as far as the rules care.
#[derive(Debug, Default)]
struct Scan {
    /// Every path of two segments or more, and every `use` tree leaf.
    paths: Vec<RawPath>,
    /// Modules declared (`mod x;`, `mod x { .. }`), with the inline modules around the declaration.
    mods: Vec<(Vec<String>, String)>,
    /// Every identifier, its line, and whether it is a macro call (`name!(`, `name![`, `name!{`).
    idents: Vec<(String, usize, bool)>,
    /// The last segment of every name in a `derive(...)` (also inside `cfg_attr`), with its line.
    derives: Vec<(String, usize)>,
}

fn ident(t: &[Token], i: usize) -> Option<&str> {
    match t.get(i) {
        Some(Token { tok: Tok::Ident(n), .. }) => Some(n.as_str()),
        _ => None,
    }
}

fn punct(t: &[Token], i: usize, c: char) -> bool {
    t.get(i).is_some_and(|x| x.tok == Tok::Punct(c))
}

fn is_sep(t: &[Token], i: usize) -> bool {
    t.get(i).is_some_and(|x| x.tok == Tok::PathSep)
}

/// The index of the bracket closing the one at `open`.
fn matching(t: &[Token], open: usize) -> Result<usize, String> {
    let mut depth = 0usize;
    for (k, tok) in t.iter().enumerate().skip(open) {
        match tok.tok {
            Tok::Punct('(' | '[' | '{') => depth += 1,
            Tok::Punct(')' | ']' | '}') => {
                depth -= 1;
                if depth == 0 {
                    return Ok(k);
                }
            }
            _ => {}
        }
    }
    Err(format!("line {}: unclosed bracket", t[open].line))
}

/// Keywords that may stand right before a leading `::` (`impl ::std::fmt::Display`).
const KEYWORDS: &[&str] = &[
    "as", "break", "const", "dyn", "else", "enum", "fn", "for", "if", "impl", "in", "let", "loop", "match", "move",
    "mut", "pub", "ref", "return", "static", "struct", "trait", "type", "unsafe", "use", "where", "while",
];

/// Whether the identifier at `i` continues a path (`a::b` at `b`, `Vec::<u8>::new` at `new`).
fn continues_a_path(t: &[Token], i: usize) -> bool {
    i >= 2 && is_sep(t, i - 1) && (punct(t, i - 2, '>') || ident(t, i - 2).is_some_and(|n| !KEYWORDS.contains(&n)))
}

/// Parses the `use` tree starting at `*i` (after `use`), appending one path per leaf.
fn use_tree(
    t: &[Token],
    i: &mut usize,
    prefix: &[(String, usize)],
    inline: &[String],
    out: &mut Vec<RawPath>,
) -> Result<(), String> {
    let mut segs = prefix.to_vec();
    if is_sep(t, *i) {
        if segs.is_empty() {
            segs.push(("::".to_string(), t[*i].line));
        }
        *i += 1;
    }
    loop {
        let tok = t.get(*i).ok_or("unterminated `use`")?;
        match &tok.tok {
            Tok::Punct('$') => *i += 1, // `$crate` in a macro
            Tok::Punct('*') => {
                *i += 1;
                out.push(RawPath { segs, inline: inline.to_vec(), binds: None, glob: true });
                return Ok(());
            }
            Tok::Punct('{') => {
                *i += 1;
                loop {
                    if punct(t, *i, '}') {
                        *i += 1;
                        return Ok(());
                    }
                    use_tree(t, i, &segs, inline, out)?;
                    if punct(t, *i, ',') {
                        *i += 1;
                    } else if !punct(t, *i, '}') {
                        return Err(format!("line {}: unexpected token in a `use` tree", tok.line));
                    }
                }
            }
            Tok::Ident(name) => {
                segs.push((name.clone(), tok.line));
                *i += 1;
                if is_sep(t, *i) {
                    *i += 1;
                    continue;
                }
                let mut binds = name.clone();
                if ident(t, *i) == Some("as") {
                    binds = ident(t, *i + 1).unwrap_or("_").to_string();
                    *i += 2;
                }
                if segs.len() > 1 && segs.last().is_some_and(|(s, _)| s == "self") {
                    segs.pop(); // `wire::{self, Fix}`: `self` is `wire`
                    if binds == "self" {
                        binds = segs.last().map_or(binds, |(s, _)| s.clone());
                    }
                }
                out.push(RawPath { segs, inline: inline.to_vec(), binds: Some(binds), glob: false });
                return Ok(());
            }
            other => return Err(format!("line {}: unexpected {other:?} in a `use` tree", tok.line)),
        }
    }
}

/// Collects the last segment of every name in the `derive(...)`s of the attribute `attr`.
fn derives_in(attr: &[Token], out: &mut Vec<(String, usize)>) -> Result<(), String> {
    for k in 0..attr.len() {
        if ident(attr, k) == Some("derive") && punct(attr, k + 1, '(') {
            let end = matching(attr, k + 1)?;
            for j in k + 2..end {
                if let Some(n) = ident(attr, j).filter(|_| !is_sep(attr, j + 1)) {
                    out.push((n.to_string(), attr[j].line));
                }
            }
        }
    }
    Ok(())
}

fn scan(text: &str) -> Result<Scan, String> {
    let t = lex(text)?;
    let mut s = Scan::default();
    // The inline modules open here, each with the brace depth of its body.
    let mut open: Vec<(String, usize)> = Vec::new();
    let inline = |open: &[(String, usize)]| open.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    let mut depth = 0usize;
    let mut i = 0;
    while i < t.len() {
        match &t[i].tok {
            Tok::Punct('{') => depth += 1,
            Tok::Punct('}') => {
                if open.last().is_some_and(|(_, d)| *d == depth) {
                    open.pop();
                }
                depth = depth.checked_sub(1).ok_or_else(|| format!("line {}: unbalanced `}}`", t[i].line))?;
            }
            Tok::Punct('#') => {
                let j = if punct(&t, i + 1, '!') { i + 2 } else { i + 1 };
                if punct(&t, j, '[') {
                    let end = matching(&t, j)?;
                    derives_in(&t[j..=end], &mut s.derives)?;
                }
            }
            Tok::Ident(k) if k == "mod" => {
                if let Some(name) = ident(&t, i + 1) {
                    if punct(&t, i + 2, '{') || punct(&t, i + 2, ';') {
                        s.mods.push((inline(&open), name.to_string()));
                    }
                    if punct(&t, i + 2, '{') {
                        open.push((name.to_string(), depth + 1));
                    }
                }
            }
            Tok::Ident(k) if k == "use" && !punct(&t, i + 1, '<') => {
                let mut j = i + 1;
                use_tree(&t, &mut j, &[], &inline(&open), &mut s.paths)?;
                if !punct(&t, j, ';') {
                    return Err(format!("line {}: `use` without `;`", t[i].line));
                }
                i = j + 1;
                continue;
            }
            Tok::Ident(first) if is_sep(&t, i + 1) && ident(&t, i + 2).is_some() && !continues_a_path(&t, i) => {
                let mut segs = Vec::new();
                if i >= 1 && is_sep(&t, i - 1) {
                    segs.push(("::".to_string(), t[i - 1].line));
                }
                segs.push((first.clone(), t[i].line));
                let mut j = i;
                while is_sep(&t, j + 1) {
                    let Some(n) = ident(&t, j + 2) else { break };
                    segs.push((n.to_string(), t[j + 2].line));
                    j += 2;
                }
                s.paths.push(RawPath { segs, inline: inline(&open), binds: None, glob: false });
                i = j + 1;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    if depth != 0 {
        return Err("unbalanced braces at the end of the file".to_string());
    }
    for (k, tok) in t.iter().enumerate() {
        if let Tok::Ident(n) = &tok.tok {
            let call =
                punct(&t, k + 1, '!') && (punct(&t, k + 2, '(') || punct(&t, k + 2, '[') || punct(&t, k + 2, '{'));
            s.idents.push((n.clone(), tok.line, call));
        }
    }
    Ok(s)
}

// ---------------------------------------------------------------------------------------------
// Resolution: from a path as written to the top-level module it lands in.
// ---------------------------------------------------------------------------------------------

/// A module: in the binary crate or the library, and its path from that crate's root.
type Module = (bool, Vec<String>);

/// The module of a file, from its path relative to `src/` (`sim/scenario.rs` is `sim::scenario`,
/// `x/mod.rs` is `x`, `lib.rs` the library's root, `main.rs` the binary's, `cli.rs` its `cli`).
fn module_of(rel: &str) -> Module {
    let mut parts: Vec<String> = rel.trim_end_matches(".rs").split('/').map(String::from).collect();
    if parts.len() > 1 && parts.last().is_some_and(|p| p == "mod") {
        parts.pop();
    }
    match parts.first().map(String::as_str) {
        Some("lib") if parts.len() == 1 => (false, Vec::new()),
        Some("main") if parts.len() == 1 => (true, Vec::new()),
        Some(b) if BINARY.contains(&b) => (true, parts),
        _ => (false, parts),
    }
}

/// The row of [`LAYERS`] a module belongs to.
fn layer_name(m: &Module) -> String {
    match m.1.first() {
        Some(top) => top.clone(),
        None if m.0 => "main".to_string(),
        None => "lib".to_string(),
    }
}

/// What resolution needs to know of the whole tree.
#[derive(Debug, Default)]
struct World {
    /// The modules declared in (or found as files under) each module.
    children: BTreeMap<Module, BTreeSet<String>>,
    /// Names the library's root re-exports (`pub use wire::Fix;`), to the module they land in.
    root_aliases: BTreeMap<String, String>,
}

/// The module and path a path lands on inside one of the two crates, or `None` for a path
/// into another crate (`std::..`, `nalgebra::..`) or through a local name (`Vec::new`).
fn resolve(p: &RawPath, file: &Module, world: &World) -> Option<Module> {
    let segs: Vec<&str> = p.segs.iter().map(|(s, _)| s.as_str()).collect();
    let rest = |k: usize| segs[k..].iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut here = file.1.clone();
    here.extend(p.inline.iter().cloned());
    match segs[0] {
        "crate" => Some((file.0, rest(1))),
        "riccati_pnt" => Some((false, rest(1))),
        "self" => {
            here.extend(rest(1));
            Some((file.0, here))
        }
        "super" => {
            let k = segs.iter().take_while(|s| **s == "super").count();
            here.truncate(here.len().saturating_sub(k));
            here.extend(rest(k));
            Some((file.0, here))
        }
        // A bare path through a child module (`wire::Fix` in lib.rs, `cli::run` in main.rs).
        name if world.children.get(&(file.0, here.clone())).is_some_and(|c| c.contains(name)) => {
            here.extend(rest(0));
            Some((file.0, here))
        }
        _ => None,
    }
}

/// The top-level module a resolved path lands in (`lib` / `main`: the root itself).
fn lands_in(target: &Module, world: &World) -> String {
    let (bin, abs) = target;
    let Some(first) = abs.first() else { return if *bin { "main" } else { "lib" }.to_string() };
    if world.children.get(&(*bin, Vec::new())).is_some_and(|c| c.contains(first)) {
        return first.clone();
    }
    if *bin {
        return "main".to_string(); // an item of main.rs
    }
    world.root_aliases.get(first).cloned().unwrap_or_else(|| first.clone())
}

// ---------------------------------------------------------------------------------------------
// The checks.
// ---------------------------------------------------------------------------------------------

/// Every `.rs` path ARCHITECTURE.md mentions, with its line (`src/x.rs`, `x.rs`, link targets).
fn rs_mentions(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        for word in line.split(|c: char| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '.' | '-'))) {
            let word = word.trim_end_matches('.').trim_start_matches("./");
            if word.len() > 3 && word.ends_with(".rs") {
                out.push((n + 1, word.to_string()));
            }
        }
    }
    out
}

/// Every violation of the files `files` (paths relative to `src/`, texts) and of the map
/// `architecture` (ARCHITECTURE.md's text); `in_repo` tells whether a path outside `src/`
/// exists in the repository.
fn check(files: &[(String, String)], architecture: Option<&str>, in_repo: &dyn Fn(&str) -> bool) -> Vec<Violation> {
    let mut out = BTreeSet::new();
    let mut add = |rule, file: &str, line, message: String| {
        out.insert(Violation { rule, file: file.to_string(), line, message });
    };

    let mut scans = Vec::new();
    let mut world = World::default();
    for (rel, text) in files {
        let module = module_of(rel);
        if let Some((last, parent)) = module.1.split_last() {
            world.children.entry((module.0, parent.to_vec())).or_default().insert(last.clone());
        }
        match scan(text) {
            Ok(s) => {
                for (inline, name) in &s.mods {
                    let mut at = module.1.clone();
                    at.extend(inline.iter().cloned());
                    world.children.entry((module.0, at)).or_default().insert(name.clone());
                }
                scans.push((format!("src/{rel}"), module, s));
            }
            Err(e) => add(Rule::Parse, &format!("src/{rel}"), 0, e),
        }
    }
    // The library root's re-exports, so `crate::Fix` lands where `Fix` lives.
    let mut aliases = BTreeMap::new();
    for (_, module, s) in scans.iter().filter(|(_, m, _)| *m == (false, Vec::new())) {
        for p in s.paths.iter().filter(|p| p.inline.is_empty()) {
            if let (Some(name), Some(target)) = (&p.binds, resolve(p, module, &world)) {
                aliases.insert(name.clone(), lands_in(&target, &world));
            }
        }
    }
    world.root_aliases = aliases;

    for (file, module, s) in &scans {
        let layer = layer_name(module);
        let Some(row) = LAYERS.iter().find(|l| l.module == layer) else {
            add(Rule::Layering, file, 0, format!("module `{layer}` has no row in LAYERS: add one"));
            continue;
        };
        for p in &s.paths {
            let (written, line) = (p.written(), p.line());
            if let Some(target) = resolve(p, module, &world) {
                let to = lands_in(&target, &world);
                if to == layer || row.may_use.contains(&to.as_str()) {
                    continue;
                }
                let why = if !module.0 && BINARY.contains(&to.as_str()) {
                    "the library may not use the binary (`cli`, `main`)".to_string()
                } else if to == "lib" || to == "main" {
                    format!("`{layer}` reaches the crate root itself: name the module")
                } else if !LAYERS.iter().any(|l| l.module == to) {
                    format!("lands in `{to}`, which is no module with a row in LAYERS")
                } else if row.may_use.is_empty() {
                    format!("`{layer}` may not use `{to}` (it may use no other crate module)")
                } else {
                    format!("`{layer}` may not use `{to}` (it may use: {})", row.may_use.join(", "))
                };
                add(Rule::Layering, file, line, format!("`{written}` — {why}"));
            }
            if row.kind == Core {
                let segs: Vec<&str> = p.segs.iter().map(|(s, _)| s.as_str()).filter(|s| *s != "::").collect();
                if segs.len() >= 2 && CORE_FORBIDDEN_PATHS.contains(&format!("{}::{}", segs[0], segs[1]).as_str()) {
                    add(
                        Rule::CorePurity,
                        file,
                        line,
                        format!("`{written}` — the core does no I/O, threads or processes"),
                    );
                }
            }
        }
        for (name, line, call) in &s.idents {
            if row.kind == Core && *call && CORE_FORBIDDEN_MACROS.contains(&name.as_str()) {
                add(Rule::CorePurity, file, *line, format!("`{name}!` — the core prints nothing"));
            } else if row.kind == Core && CORE_FORBIDDEN_NAMES.contains(&name.as_str()) {
                add(
                    Rule::CorePurity,
                    file,
                    *line,
                    format!("`{name}` — the core reads no clock, knows no serde, async, HTTP or logging"),
                );
            } else if matches!(row.kind, Contract | Plain) && ASYNC_HTTP.contains(&name.as_str()) {
                add(
                    Rule::AsyncHttp,
                    file,
                    *line,
                    format!("`{name}` — only src/server and the binary are async / HTTP"),
                );
            }
        }
        if row.kind != Contract {
            for (name, line) in s.derives.iter().filter(|(n, _)| n == "Serialize" || n == "Deserialize") {
                add(Rule::SerdeDerive, file, *line, format!("`derive({name})` — serde is derived only in src/wire"));
            }
        }
    }

    match architecture {
        None => add(Rule::MapMissing, "ARCHITECTURE.md", 0, "missing at the repository root".to_string()),
        Some(text) => {
            let sources: BTreeSet<&str> = files.iter().map(|(rel, _)| rel.as_str()).collect();
            let mut named = BTreeSet::new();
            for (line, word) in rs_mentions(text) {
                let rel = word.strip_prefix("src/").unwrap_or(&word);
                if sources.contains(rel) {
                    named.insert(rel.to_string());
                } else if word.starts_with("src/") || !in_repo(&word) {
                    add(
                        Rule::MapStale,
                        "ARCHITECTURE.md",
                        line,
                        format!(
                            "names `{word}`, no file under src/ nor of the repo (name files by their path relative to src/)"
                        ),
                    );
                }
            }
            for rel in sources.iter().filter(|rel| !named.contains(**rel)) {
                add(Rule::MapMissing, &format!("src/{rel}"), 0, "not named in ARCHITECTURE.md".to_string());
            }
        }
    }
    out.into_iter().collect()
}

/// The report: every violation, grouped by rule.
fn report(violations: &[Violation]) -> String {
    let mut out = format!("the architecture does not hold ({} violations):\n", violations.len());
    let mut rule = None;
    for v in violations {
        if rule != Some(v.rule) {
            rule = Some(v.rule);
            out.push_str(&format!("\n{}:\n", v.rule.title()));
        }
        let at = if v.line == 0 { v.file.clone() } else { format!("{}:{}", v.file, v.line) };
        out.push_str(&format!("  {at}: {}\n", v.message));
    }
    out
}

/// Every `.rs` file under `dir`, as paths relative to `root` with `/` separators.
fn rust_files(root: &Path, dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(root, &path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root).unwrap();
            out.push(rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/"));
        }
    }
}

#[test]
fn the_architecture_holds() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = repo.join("src");
    let mut rels = Vec::new();
    rust_files(&src, &src, &mut rels);
    rels.sort();
    let files: Vec<(String, String)> =
        rels.into_iter().map(|rel| (rel.clone(), std::fs::read_to_string(src.join(&rel)).unwrap())).collect();
    let architecture = std::fs::read_to_string(repo.join("ARCHITECTURE.md")).ok();
    let violations = check(&files, architecture.as_deref(), &|p| repo.join(p).is_file());
    assert!(violations.is_empty(), "{}", report(&violations));
}

// ---------------------------------------------------------------------------------------------
// The parser's own tests.
// ---------------------------------------------------------------------------------------------

/// The crate references of one file `rel` (relative to `src/`): `(written, line, lands in)`.
fn refs(rel: &str, text: &str) -> Vec<(String, usize, String)> {
    let module = module_of(rel);
    let s = scan(text).unwrap();
    let mut world = World::default();
    world.children.insert((false, Vec::new()), LIBRARY.iter().map(|m| m.to_string()).collect());
    world.children.insert((true, Vec::new()), ["cli".to_string()].into());
    for (inline, name) in &s.mods {
        let mut at = module.1.clone();
        at.extend(inline.iter().cloned());
        world.children.entry((module.0, at)).or_default().insert(name.clone());
    }
    s.paths
        .iter()
        .filter_map(|p| resolve(p, &module, &world).map(|t| (p.written(), p.line(), lands_in(&t, &world))))
        .collect()
}

/// Just where the references land.
fn targets(rel: &str, text: &str) -> Vec<String> {
    refs(rel, text).into_iter().map(|(_, _, t)| t).collect()
}

#[test]
fn use_trees_of_any_shape_are_seen() {
    let text = "use crate::{wire, x};\n\
                use crate::wire::{self, Fix};\n\
                pub use crate::{\n    observer::{engine::Dynamics, linalg},\n    session::Session,\n};\n\
                pub(crate) use ::std::fs;\n";
    let found = refs("observer/engine.rs", text);
    let written: Vec<(&str, usize, &str)> = found.iter().map(|(w, l, t)| (w.as_str(), *l, t.as_str())).collect();
    assert_eq!(
        written,
        [
            ("crate::wire", 1, "wire"),
            ("crate::x", 1, "x"),
            ("crate::wire", 2, "wire"),
            ("crate::wire::Fix", 2, "wire"),
            ("crate::observer::engine::Dynamics", 4, "observer"),
            ("crate::observer::linalg", 4, "observer"),
            ("crate::session::Session", 5, "session"),
        ]
    );
}

#[test]
fn comments_and_literals_are_not_code() {
    let text = r####"
        // crate::wire
        /// crate::wire
        //! crate::wire
        /* crate::wire /* nested crate::wire */ still a comment: crate::wire */
        /** crate::wire */
        let a = "crate::wire \" crate::wire";
        let b = r#"crate::wire "quoted" crate::wire"#;
        let c = b"crate::wire";
        let d = br##"crate::wire "# crate::wire"##;
        let e = ('"', '\'', b'"', '\\', '\u{2f}');
        fn f<'a>(x: &'a str) -> &'static str { "crate::wire" }
        let g = crate::sim::Scenario::new();
    "####;
    assert_eq!(refs("observer/engine.rs", text), [("crate::sim::Scenario::new".to_string(), 13, "sim".to_string())]);
}

#[test]
fn nested_block_comments_end_where_they_end() {
    let text = "/* a /* b /* c */ crate::wire */ crate::wire */ crate::sim::X;\n/* crate::gnss */ crate::session::Y;";
    assert_eq!(targets("observer/mod.rs", text), ["sim", "session"]);
}

#[test]
fn a_path_split_over_lines_still_counts() {
    let text = "let x = crate\n    ::wire // a comment\n    ::Fix;\nlet y = crate:: /* in between */ sim::Z;";
    assert_eq!(
        refs("observer/mod.rs", text),
        [("crate::wire::Fix".to_string(), 3, "wire".to_string()), ("crate::sim::Z".to_string(), 4, "sim".to_string())]
    );
}

#[test]
fn super_and_self_resolve_from_the_files_module() {
    assert_eq!(targets("sim/scenario.rs", "use super::super::constellation;"), ["constellation"]);
    assert_eq!(targets("sim/scenario.rs", "use super::super::wire::Fix;"), ["wire"]);
    assert_eq!(targets("sim/scenario.rs", "use super::rng::Rng; let x = self::inner::f();"), ["sim", "sim"]);
    assert_eq!(targets("observer/refine.rs", "fn f(d: super::engine::Dynamics) {}"), ["observer"]);
    // `x/mod.rs` is the module `x`, `x.rs` too: their `super` is the crate root.
    assert_eq!(targets("observer/mod.rs", "use super::wire;"), ["wire"]);
    assert_eq!(targets("wire.rs", "let e: super::observer::Epoch;"), ["observer"]);
    // An inline module is one level deeper.
    let text = "mod tests {\n    use super::super::wire;\n    use super::*;\n}\nuse super::super::wire;";
    assert_eq!(targets("observer/engine.rs", text), ["observer", "observer", "wire"]);
    // A glob of the crate root lands in the root.
    assert_eq!(targets("observer/mod.rs", "use super::*;"), ["lib"]);
}

#[test]
fn bare_paths_resolve_through_declared_modules() {
    assert_eq!(targets("lib.rs", "pub mod wire;\npub use wire::Fix;\npub use observer::engine;"), ["wire", "observer"]);
    let main = "mod cli;\nfn main() { cli::run(); riccati_pnt::server::serve(); }";
    assert_eq!(targets("main.rs", main), ["cli", "server"]);
    assert_eq!(
        targets("cli.rs", "use riccati_pnt::{gnss::{self, output::FixWriter}, wire};"),
        ["gnss", "gnss", "wire"]
    );
    // A child module named like a top-level one is the child.
    assert_eq!(targets("observability/mod.rs", "pub mod geodesy;\nlet g = geodesy::wgs84();"), ["observability"]);
    // Not a crate path at all.
    assert!(targets("observer/mod.rs", "let v = Vec::<u8>::new(); let m = nalgebra::Matrix3::zeros();").is_empty());
}

#[test]
fn derives_are_seen_across_lines_and_paths() {
    let text = "#[derive(\n    Debug,\n    serde::Serialize,\n)]\nstruct A;\n\
                #[cfg_attr(test, derive(Clone, Deserialize))]\nstruct B;\n\
                #[derive(Debug)] // Serialize\nstruct C;";
    let s = scan(text).unwrap();
    let serde: Vec<(&str, usize)> =
        s.derives.iter().filter(|(n, _)| n.contains("erialize")).map(|(n, l)| (n.as_str(), *l)).collect();
    assert_eq!(serde, [("Serialize", 3), ("Deserialize", 6)]);
}

#[test]
fn module_paths_of_files() {
    let path = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    assert_eq!(module_of("sim/scenario.rs"), (false, path(&["sim", "scenario"])));
    assert_eq!(module_of("gnss/mod.rs"), (false, path(&["gnss"])));
    assert_eq!(module_of("session.rs"), (false, path(&["session"])));
    assert_eq!(module_of("lib.rs"), (false, path(&[])));
    assert_eq!(module_of("main.rs"), (true, path(&[])));
    assert_eq!(module_of("cli.rs"), (true, path(&["cli"])));
}

#[test]
fn every_rule_reports_every_violation_with_file_line_and_reference() {
    let files = [
        ("lib.rs", "pub mod observer;\npub mod wire;\npub mod session;\npub mod sim;"),
        ("observer/mod.rs", "use crate::{wire, sim};\nuse std::time::Instant;\nlet observer_instant_foo = 1;"),
        ("observer/io.rs", "use std::{fs, io::Read};\nfn f() { println!(\"{}\", serde_json::to_string(&1)); }"),
        ("observer/fine.rs", "let print = 1; if print != 2 {} // std::fs tokio\nlet s = \"Instant println!()\";"),
        ("session.rs", "use tokio::sync::Mutex;\n#[derive(\n  Debug,\n  serde::Deserialize)]\nstruct S;"),
        ("wire.rs", "#[derive(serde::Serialize)]\npub struct Fix;"),
        ("sim/mod.rs", "use crate::cli::Args;"),
    ];
    let files: Vec<(String, String)> = files.iter().map(|(r, t)| (r.to_string(), t.to_string())).collect();
    let map = "`lib.rs`, [`observer/mod.rs`](src/observer/mod.rs), src/observer/io.rs, `gone.rs`,\n\
               `observer/fine.rs` `session.rs` `wire.rs` `sim/mod.rs` tests/integration/tidy.rs.";
    let found: Vec<String> = check(&files, Some(map), &|p| p == "tests/integration/tidy.rs")
        .iter()
        .map(|v| format!("{:?} {}:{} {}", v.rule, v.file, v.line, v.message))
        .collect();
    let expected = [
        "Layering src/observer/mod.rs:1 `crate::wire` — `observer` may not use `wire` (it may use: persist, geodesy)",
        "Layering src/observer/mod.rs:1 `crate::sim` — `observer` may not use `sim` (it may use: persist, geodesy)",
        "Layering src/sim/mod.rs:1 `crate::cli::Args` — the library may not use the binary (`cli`, `main`)",
        "CorePurity src/observer/io.rs:1 `std::fs` — the core does no I/O, threads or processes",
        "CorePurity src/observer/io.rs:1 `std::io::Read` — the core does no I/O, threads or processes",
        "CorePurity src/observer/io.rs:2 `println!` — the core prints nothing",
        "CorePurity src/observer/io.rs:2 `serde_json` — the core reads no clock, knows no serde, async, HTTP or logging",
        "CorePurity src/observer/mod.rs:2 `Instant` — the core reads no clock, knows no serde, async, HTTP or logging",
        "AsyncHttp src/session.rs:1 `tokio` — only src/server and the binary are async / HTTP",
        "SerdeDerive src/session.rs:4 `derive(Deserialize)` — serde is derived only in src/wire",
        "MapStale ARCHITECTURE.md:1 names `gone.rs`, no file under src/ nor of the repo (name files by their path relative to src/)",
    ];
    let mut expected: Vec<String> = expected.iter().map(|s| s.to_string()).collect();
    expected.sort();
    let mut sorted = found.clone();
    sorted.sort();
    assert_eq!(sorted, expected, "{found:#?}");
}

#[test]
fn architecture_md_mentions_in_every_form() {
    let text = "`src/observer/engine.rs`, [`gnss/mod.rs`](src/gnss/mod.rs) and lib.rs.\n(`wire/service.rs`) ./main.rs";
    let words: Vec<(usize, String)> = rs_mentions(text);
    let words: Vec<(usize, &str)> = words.iter().map(|(l, w)| (*l, w.as_str())).collect();
    assert_eq!(
        words,
        [
            (1, "src/observer/engine.rs"),
            (1, "gnss/mod.rs"),
            (1, "src/gnss/mod.rs"),
            (1, "lib.rs"),
            (2, "wire/service.rs"),
            (2, "main.rs")
        ]
    );
}
