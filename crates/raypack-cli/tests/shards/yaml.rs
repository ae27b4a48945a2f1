//! A reader of the YAML subset Kubernetes manifests are written in — block mappings and
//! sequences by indentation, `---` between documents, plain and quoted scalars, `[a, b]`
//! flow sequences of scalars, `|`/`>` block scalars, `#` comments — strict about the rest
//! (tabs, stray indentation, a key without a colon), so that a malformed manifest fails.

/// A YAML node: every scalar is kept as its text.
#[derive(Clone, Debug, PartialEq)]
pub enum Node {
    Str(String),
    Map(Vec<(String, Node)>),
    Seq(Vec<Node>),
}

impl Node {
    /// The value under `key` of a mapping.
    pub fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(m) => m.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// The value at a path of mapping keys.
    pub fn at(&self, path: &[&str]) -> Option<&Node> {
        path.iter().try_fold(self, |n, k| n.get(k))
    }

    pub fn str(&self) -> Option<&str> {
        match self {
            Node::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn seq(&self) -> Option<&[Node]> {
        match self {
            Node::Seq(v) => Some(v),
            _ => None,
        }
    }
}

#[derive(Clone, Debug)]
struct Line {
    number: usize,
    indent: usize,
    text: String,
}

/// Parses every document of `text`.
pub fn parse_documents(text: &str) -> Result<Vec<Node>, String> {
    let mut docs = Vec::new();
    let mut lines = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let number = k + 1;
        if raw.contains('\t') {
            return Err(format!("line {number}: a tab (YAML indents with spaces)"));
        }
        if raw.trim_end() == "---" {
            docs.push(std::mem::take(&mut lines));
            continue;
        }
        let body = raw.trim_start();
        lines.push(Line {
            number,
            indent: raw.len() - body.len(),
            text: body.trim_end().to_owned(),
        });
    }
    docs.push(lines);
    docs.into_iter()
        .filter(|d| d.iter().any(|l| !is_blank(&l.text)))
        .map(|lines| {
            let mut p = Parser { lines, pos: 0 };
            p.skip_blank();
            let indent = p.lines.get(p.pos).map_or(0, |l| l.indent);
            let node = p.block(indent)?;
            p.skip_blank();
            match p.lines.get(p.pos) {
                Some(l) => Err(format!("line {}: unexpected indentation", l.number)),
                None => Ok(node),
            }
        })
        .collect()
}

fn is_blank(text: &str) -> bool {
    text.is_empty() || text.starts_with('#')
}

struct Parser {
    lines: Vec<Line>,
    pos: usize,
}

impl Parser {
    fn skip_blank(&mut self) {
        while self.lines.get(self.pos).is_some_and(|l| is_blank(&l.text)) {
            self.pos += 1;
        }
    }

    /// The next non-blank line, if it is indented exactly `indent`.
    fn peek_at(&mut self, indent: usize) -> Option<Line> {
        self.skip_blank();
        self.lines
            .get(self.pos)
            .filter(|l| l.indent == indent)
            .cloned()
    }

    /// A mapping or sequence whose entries start at column `indent`.
    fn block(&mut self, indent: usize) -> Result<Node, String> {
        let first = self.peek_at(indent).ok_or("an empty block")?;
        if first.text == "-" || first.text.starts_with("- ") {
            self.sequence(indent)
        } else {
            self.mapping(indent)
        }
    }

    fn sequence(&mut self, indent: usize) -> Result<Node, String> {
        let mut items = Vec::new();
        while let Some(line) = self.peek_at(indent) {
            let Some(rest) = line.text.strip_prefix('-') else {
                break;
            };
            if !(rest.is_empty() || rest.starts_with(' ')) {
                break;
            }
            let item = rest.trim_start();
            if item.is_empty() {
                self.pos += 1;
                items.push(self.nested(indent)?);
                continue;
            }
            // The item's content continues as a block at its own column.
            let column = indent + line.text.len() - item.len();
            if matches!(item, "|" | "|-" | ">" | ">-") {
                self.pos += 1;
                items.push(self.block_scalar(indent, item.starts_with('>')));
            } else if item.contains(": ") || item.ends_with(':') {
                self.lines[self.pos] = Line {
                    indent: column,
                    text: item.to_owned(),
                    ..line
                };
                items.push(self.mapping(column)?);
            } else {
                self.pos += 1;
                items.push(scalar(item, line.number)?);
            }
        }
        Ok(Node::Seq(items))
    }

    fn mapping(&mut self, indent: usize) -> Result<Node, String> {
        let mut entries: Vec<(String, Node)> = Vec::new();
        while let Some(line) = self.peek_at(indent) {
            if line.text.starts_with("- ") || line.text == "-" {
                break;
            }
            let (key, value) = split_key(&line.text)
                .ok_or_else(|| format!("line {}: expected KEY: VALUE", line.number))?;
            if entries.iter().any(|(k, _)| *k == key) {
                return Err(format!("line {}: key {key} twice", line.number));
            }
            self.pos += 1;
            let node = match value {
                "" => match self.peek_at(indent) {
                    // A sequence may sit at its key's own indentation.
                    Some(l) if l.text.starts_with("- ") => self.sequence(indent)?,
                    _ => self.nested(indent)?,
                },
                "|" | "|-" | ">" | ">-" => self.block_scalar(indent, value.starts_with('>')),
                v => scalar(v, line.number)?,
            };
            entries.push((key, node));
        }
        Ok(Node::Map(entries))
    }

    /// The block under a line indented `indent`: more indented than it.
    fn nested(&mut self, indent: usize) -> Result<Node, String> {
        self.skip_blank();
        match self.lines.get(self.pos) {
            Some(l) if l.indent > indent => {
                let inner = l.indent;
                self.block(inner)
            }
            _ => Ok(Node::Str(String::new())),
        }
    }

    /// The lines more indented than `indent`, joined by newlines (`|`) or spaces (`>`).
    fn block_scalar(&mut self, indent: usize, folded: bool) -> Node {
        let mut parts = Vec::new();
        while let Some(l) = self.lines.get(self.pos) {
            if !l.text.is_empty() && l.indent <= indent {
                break;
            }
            parts.push(l.text.clone());
            self.pos += 1;
        }
        Node::Str(parts.join(if folded { " " } else { "\n" }))
    }
}

/// `key: value` (or `key:`), the value's comment removed.
fn split_key(text: &str) -> Option<(String, &str)> {
    let (key, value) = match text.split_once(": ") {
        Some((k, v)) => (k, v),
        None => (text.strip_suffix(':')?, ""),
    };
    let key = key.trim();
    if key.is_empty() || key.contains(' ') && !key.starts_with(['"', '\'']) {
        return None;
    }
    Some((unquote(key).to_owned(), strip_comment(value).trim()))
}

/// `v` without a trailing ` # comment` (which can only follow a quoted value's closing quote).
fn strip_comment(v: &str) -> &str {
    let v = v.trim();
    if let Some(q) = v.chars().next().filter(|c| matches!(c, '"' | '\'')) {
        return v[1..].find(q).map_or(v, |i| &v[..i + 2]);
    }
    v.find(" #").map_or(v, |i| v[..i].trim_end())
}

fn unquote(s: &str) -> &str {
    for q in ['"', '\''] {
        if let Some(inner) = s.strip_prefix(q).and_then(|r| r.strip_suffix(q)) {
            return inner;
        }
    }
    s
}

fn scalar(v: &str, number: usize) -> Result<Node, String> {
    let v = strip_comment(v).trim();
    if let Some(inner) = v.strip_prefix('[') {
        let inner = inner
            .strip_suffix(']')
            .ok_or_else(|| format!("line {number}: unclosed ["))?;
        return Ok(Node::Seq(
            inner
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(|s| Node::Str(unquote(s).to_owned()))
                .collect(),
        ));
    }
    if v.starts_with(['"', '\'']) && unquote(v).len() == v.len() {
        return Err(format!("line {number}: unclosed quote in {v}"));
    }
    Ok(Node::Str(unquote(v).to_owned()))
}

#[test]
fn the_subset_parses_and_malformed_text_fails() {
    let text = "a: 1\nb:\n  c: \"x y\"  # note\n  d:\n    - 1\n    - e: 2\n      f: [p, q]\n\
                \x20   - >-\n      three\n      four\ng: >-\n  one\n  two\n---\nh:\n- i\n";
    let docs = parse_documents(text).expect("parses");
    assert_eq!(docs.len(), 2);
    let s = |n: Option<&Node>| n.and_then(Node::str).map(str::to_owned);
    assert_eq!(s(docs[0].at(&["b", "c"])), Some("x y".into()));
    let d = docs[0]
        .at(&["b", "d"])
        .and_then(Node::seq)
        .expect("d is a list");
    assert_eq!(
        s(d[1].get("f").and_then(|f| f.seq()).map(|f| &f[1])),
        Some("q".into())
    );
    assert_eq!(s(d[1].get("e")), Some("2".into()));
    assert_eq!(s(d.get(2)), Some("three four".into()));
    assert_eq!(s(docs[0].get("g")), Some("one two".into()));
    assert_eq!(
        docs[1].get("h").and_then(Node::seq).map(<[Node]>::len),
        Some(1)
    );
    for bad in [
        "a: 1\n   b: 2\n",
        "a:\n\tb: 1\n",
        "a: 1\njust text\n",
        "a: \"open\n",
        "a: 1\na: 2\n",
    ] {
        assert!(parse_documents(bad).is_err(), "accepted: {bad:?}");
    }
}
