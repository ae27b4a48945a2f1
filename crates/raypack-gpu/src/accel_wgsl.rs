//! The composed traversal WGSL turned into a library for the caller's shaders, token by token:
//! WGSL has no modules, so the source of a kernel variant (`compose.rs`) is split into its
//! top-level items, the functions that read the `ANY_HIT` override are duplicated into a
//! closest-hit and an any-hit copy (both queries live in one module), the overrides become
//! literals, only what the two entry functions reach is kept, every top-level name gets the
//! `rp_` (values) or `Rp` (types) prefix, and the bindings move to the caller's chosen group.
//! No traversal code is written twice: the module is the kernels' own source.

use std::collections::{HashMap, HashSet};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Ident,
    Number,
    Comment,
    Space,
    Punct,
}

#[derive(Clone, Copy, Debug)]
struct Token<'a> {
    kind: Kind,
    text: &'a str,
    /// An identifier that may name a top-level item (not a member access `.x` and not a
    /// struct field's declaration).
    renamable: bool,
}

fn tokenize(src: &str) -> Vec<Token<'_>> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let word = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < b.len() {
        let start = i;
        let c = b[i];
        let kind = if src[i..].starts_with("//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
            Kind::Comment
        } else if src[i..].starts_with("/*") {
            // WGSL block comments nest.
            let mut depth = 0;
            while i < b.len() {
                if src[i..].starts_with("/*") {
                    depth += 1;
                    i += 2;
                } else if src[i..].starts_with("*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            Kind::Comment
        } else if c.is_ascii_whitespace() {
            while i < b.len() && b[i].is_ascii_whitespace() {
                i += 1;
            }
            Kind::Space
        } else if c.is_ascii_alphabetic() || c == b'_' {
            while i < b.len() && word(b[i]) {
                i += 1;
            }
            Kind::Ident
        } else if c.is_ascii_digit() {
            while i < b.len() && (word(b[i]) || b[i] == b'.') {
                i += 1;
            }
            Kind::Number
        } else {
            i += src[i..].chars().next().map_or(1, char::len_utf8);
            Kind::Punct
        };
        out.push(Token {
            kind,
            text: &src[start..i],
            renamable: kind == Kind::Ident,
        });
    }
    out
}

/// One top-level item: its tokens (leading comments included), keyword and name.
#[derive(Clone, Debug)]
struct Item<'a> {
    tokens: Vec<Token<'a>>,
    keyword: &'a str,
    name: String,
}

impl Item<'_> {
    /// The top-level names the item may refer to.
    fn refs(&self) -> impl Iterator<Item = &str> {
        self.tokens.iter().filter(|t| t.renamable).map(|t| t.text)
    }
}

const KEYWORDS: [&str; 6] = ["fn", "struct", "const", "override", "var", "alias"];

fn split(src: &str) -> Vec<Item<'_>> {
    let mut items = Vec::new();
    let mut cur: Vec<Token<'_>> = Vec::new();
    let mut depth = 0i32;
    for t in tokenize(src) {
        let significant = !matches!(t.kind, Kind::Space | Kind::Comment);
        cur.push(t);
        if !significant {
            continue;
        }
        match t.text {
            "{" => depth += 1,
            "}" => depth -= 1,
            _ => {}
        }
        if depth == 0 && (t.text == ";" || t.text == "}") {
            items.push(finish_item(std::mem::take(&mut cur)));
        }
    }
    items
}

/// Finds the keyword and name of an item and marks which identifiers may be renamed.
fn finish_item(mut tokens: Vec<Token<'_>>) -> Item<'_> {
    let sig: Vec<usize> = (0..tokens.len())
        .filter(|&k| !matches!(tokens[k].kind, Kind::Space | Kind::Comment))
        .collect();
    let mut keyword = "";
    let mut name = String::new();
    let mut angle = 0;
    for (n, &k) in sig.iter().enumerate() {
        let t = tokens[k];
        if keyword.is_empty() {
            if t.kind == Kind::Ident && KEYWORDS.contains(&t.text) && n > 0 {
                let prev = tokens[sig[n - 1]].text;
                // `@compute` and `@workgroup_size(..)` are attributes, not keywords.
                if prev != "@" {
                    keyword = t.text;
                }
            } else if t.kind == Kind::Ident && KEYWORDS.contains(&t.text) {
                keyword = t.text;
            }
            continue;
        }
        match t.text {
            "<" => angle += 1,
            ">" => angle -= 1,
            _ if angle == 0 && t.kind == Kind::Ident => {
                name = t.text.to_string();
                break;
            }
            _ => {}
        }
    }
    let is_struct = keyword == "struct";
    for n in 0..sig.len() {
        let k = sig[n];
        if tokens[k].kind != Kind::Ident {
            continue;
        }
        let prev = n.checked_sub(1).map(|p| tokens[sig[p]].text);
        let next = sig.get(n + 1).map(|&q| tokens[q].text);
        let member = prev == Some(".");
        let field = is_struct && next == Some(":");
        let attribute = prev == Some("@");
        if member || field || attribute {
            tokens[k].renamable = false;
        }
    }
    Item {
        tokens,
        keyword,
        name,
    }
}

/// What the transformation needs to know of the variant.
#[derive(Clone, Debug)]
pub(crate) struct Spec {
    /// The two entries: the variant's single-ray function and its any-hit copy.
    pub root: &'static str,
    /// Overrides replaced by literals (the query's `ANY_HIT` is set per copy).
    pub literals: Vec<(&'static str, String)>,
    /// `(group, binding)` of each kept global, by name, in the caller's module.
    pub bindings: HashMap<&'static str, (u32, u32)>,
    /// Group the scene's bindings (group 1 of the kernels) move to.
    pub scene_group: u32,
}

/// The query override duplicated per copy.
const ANY_HIT: &str = "ANY_HIT";
/// Suffix of the any-hit copies.
const ANY_SUFFIX: &str = "_any";

/// The prefixed name of a top-level item.
pub(crate) fn prefixed(name: &str, keyword: &str) -> String {
    if keyword == "struct" || keyword == "alias" {
        format!("Rp{name}")
    } else {
        format!("rp_{name}")
    }
}

/// The library: the items `spec.root` and its any-hit copy reach, transformed as the module
/// doc says; the prefixed names of both entries are `rp_<root>` and `rp_<root>_any`.
pub(crate) fn library(src: &str, spec: &Spec) -> Result<String, String> {
    let items = split(src);
    let by_name: HashMap<&str, usize> = items
        .iter()
        .enumerate()
        .filter(|(_, it)| !it.name.is_empty())
        .map(|(k, it)| (it.name.as_str(), k))
        .collect();
    if !by_name.contains_key(spec.root) {
        return Err(format!("the composed source has no function {}", spec.root));
    }
    // Functions that read ANY_HIT, directly or through a call: one copy per query.
    let mut dup: HashSet<&str> = HashSet::new();
    loop {
        let before = dup.len();
        for it in items.iter().filter(|it| it.keyword == "fn") {
            if it.refs().any(|r| r == ANY_HIT || dup.contains(r)) {
                dup.insert(it.name.as_str());
            }
        }
        if dup.len() == before {
            break;
        }
    }
    let literal: HashMap<&str, &str> = spec
        .literals
        .iter()
        .map(|(n, v)| (*n, v.as_str()))
        .collect();
    // Emitted items: (item, any-hit copy?, own name).
    let mut emitted: Vec<(usize, bool, String)> = Vec::new();
    for (k, it) in items.iter().enumerate() {
        emitted.push((k, false, it.name.clone()));
        if dup.contains(it.name.as_str()) {
            emitted.push((k, true, format!("{}{ANY_SUFFIX}", it.name)));
        }
    }
    let emitted_by_name: HashMap<&str, usize> = emitted
        .iter()
        .enumerate()
        .filter(|(_, e)| !e.2.is_empty())
        .map(|(k, e)| (e.2.as_str(), k))
        .collect();
    // The name a reference resolves to inside an emitted item.
    let resolve = |r: &str, any: bool| -> String {
        if any && dup.contains(r) {
            format!("{r}{ANY_SUFFIX}")
        } else {
            r.to_string()
        }
    };
    // Reachability from the two entries.
    let mut keep = vec![false; emitted.len()];
    let any_root = format!("{}{ANY_SUFFIX}", spec.root);
    let mut todo: Vec<usize> = [spec.root, any_root.as_str()]
        .iter()
        .filter_map(|n| emitted_by_name.get(n).copied())
        .collect();
    while let Some(e) = todo.pop() {
        if std::mem::replace(&mut keep[e], true) {
            continue;
        }
        let (k, any, _) = &emitted[e];
        for r in items[*k].refs() {
            if r == ANY_HIT || literal.contains_key(r) {
                continue;
            }
            if let Some(&t) = emitted_by_name.get(resolve(r, *any).as_str()) {
                todo.push(t);
            }
        }
    }
    let keyword_of: HashMap<&str, &str> = emitted
        .iter()
        .map(|(k, _, n)| (n.as_str(), items[*k].keyword))
        .collect();
    let mut out = String::new();
    for (e, (k, any, _)) in emitted.iter().enumerate() {
        if !keep[e] {
            continue;
        }
        let it = &items[*k];
        let text = emit(it, *any, &resolve, &literal, &keyword_of, spec)?;
        out.push_str(text.trim_start_matches('\n'));
        out.push('\n');
    }
    Ok(out)
}

/// One emitted item's text.
fn emit(
    it: &Item<'_>,
    any: bool,
    resolve: &dyn Fn(&str, bool) -> String,
    literal: &HashMap<&str, &str>,
    keyword_of: &HashMap<&str, &str>,
    spec: &Spec,
) -> Result<String, String> {
    let mut s = String::new();
    // `@group(G) @binding(B)` of a global: the numbers after `group (` and `binding (`.
    let mut attr: Option<&str> = None;
    let place = spec.bindings.get(it.name.as_str()).copied();
    for t in &it.tokens {
        match t.kind {
            Kind::Ident if t.text == "override" && it.keyword == "override" => s.push_str("const"),
            Kind::Ident if !t.renamable => {
                if t.text == "group" || t.text == "binding" {
                    attr = Some(t.text);
                }
                s.push_str(t.text);
            }
            Kind::Ident => {
                if t.text == ANY_HIT {
                    s.push_str(if any { "true" } else { "false" });
                } else if let Some(v) = literal.get(t.text) {
                    s.push_str(v);
                } else {
                    let r = resolve(t.text, any);
                    match keyword_of.get(r.as_str()) {
                        Some(kw) => s.push_str(&prefixed(&r, kw)),
                        None => s.push_str(t.text),
                    }
                }
            }
            Kind::Number if attr.is_some() => {
                let n = match (attr, place) {
                    (Some("group"), Some((g, _))) => g,
                    (Some("binding"), Some((_, b))) => b,
                    (Some("group"), None) if t.text == "1" => spec.scene_group,
                    (Some("binding"), None) => t.text.parse().map_err(|_| "bad binding")?,
                    _ => {
                        return Err(format!(
                            "global {} in group {} has no place in the module",
                            it.name, t.text
                        ));
                    }
                };
                s.push_str(&n.to_string());
                attr = None;
            }
            _ => s.push_str(t.text),
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_fields_and_comments_keep_their_names() {
        let src = "struct Hit { t: f32, prim: u32, }\n\
                   // Hit: a comment\n\
                   @group(1) @binding(2) var<storage, read> hits: array<Hit>;\n\
                   override ANY_HIT: bool = false;\n\
                   fn t(h: Hit) -> f32 { return h.t; }\n\
                   fn leaf() -> bool { if ANY_HIT { return true; } return false; }\n\
                   fn root(i: u32) -> f32 { let b = leaf(); return t(hits[i]); }\n\
                   fn unused() {}\n";
        let spec = Spec {
            root: "root",
            literals: vec![],
            bindings: HashMap::new(),
            scene_group: 3,
        };
        let out = library(src, &spec).expect("library");
        assert!(out.contains("struct RpHit { t: f32, prim: u32, }"), "{out}");
        assert!(out.contains("// Hit: a comment"), "{out}");
        assert!(out.contains("@group(3) @binding(2) var<storage, read> rp_hits: array<RpHit>;"));
        assert!(
            out.contains("fn rp_t(h: RpHit) -> f32 { return h.t; }"),
            "{out}"
        );
        assert!(out.contains("fn rp_leaf() -> bool { if false {"), "{out}");
        assert!(
            out.contains("fn rp_leaf_any() -> bool { if true {"),
            "{out}"
        );
        assert!(
            out.contains("let b = rp_leaf_any(); return rp_t(rp_hits[i]);"),
            "{out}"
        );
        assert!(!out.contains("unused") && !out.contains("ANY_HIT"), "{out}");
    }
}
