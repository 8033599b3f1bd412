//! Token fingerprints of Rust sources: what a stage's cache key hashes instead of source text.
//!
//! Shared by `build.rs` and `tests/fingerprint.rs` through `#[path]`; not a module of the library
//! (it needs `syn`, a build- and dev-dependency only). The rule, documented in
//! `docs/pipeline.md`, in short:
//!
//! - each file is parsed with `syn`; comments, whitespace, doc comments (`#[doc]`), items under
//!   `#[cfg(test)]` and attribute-less `mod x;` declarations are dropped; every other top-level
//!   item (each member of an inherent `impl` block, with the block's header) is serialised token
//!   by token (spacing kept only between two punctuation characters that
//!   Rust could glue into one operator, `&&` vs `& &`) and hashed;
//! - a set's fingerprint hashes the sorted multiset of its item hashes, so reordering items or
//!   moving one between files of the set changes nothing;
//! - `use` declarations are flattened into (name → absolute path) imports; an import of an item
//!   defined in the set is dropped (moving the item changes its path, not its meaning), the others
//!   count once per set whatever file holds them;
//! - where the file an item sits in can change what its names mean, the item is bound to its
//!   module (its hash includes the module path, so a move is a change): a name defined or
//!   imported with two meanings in the set, or one that is also a prelude name, binds every item
//!   defining, importing or mentioning it; a glob import of a module outside the set binds its
//!   whole module;
//! - a file that does not parse is hashed as raw text with its path (conservative).
use proc_macro2::{Delimiter, Spacing, TokenStream, TokenTree};
use quote::ToTokens;
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};

/// Version of this rule; part of every set fingerprint (changing the rule invalidates entries).
pub const SCHEME: &str = "granstudy-code-tokens-1";

/// sha256 hex of a string.
pub fn sha_hex(s: &str) -> String {
    Sha256::digest(s.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// One top-level item of a file, as hashed.
#[derive(Debug, Clone)]
pub struct Item {
    /// For messages: `fn name`, `impl Trait for Type`, `struct Name`, `#![...]`.
    pub label: String,
    /// The name this item defines in its module, if any.
    pub defines: Option<String>,
    /// sha256 of the canonical token text.
    pub hash: String,
    /// Every identifier in the item (the names it may refer to).
    pub mentions: BTreeSet<String>,
    /// A `macro_rules!` definition (its mentions count for every item invoking it).
    pub is_macro: bool,
    /// Inner attributes (`#![...]`) apply to their module: always bound to it.
    pub module_attr: bool,
}

/// One leaf of a `use` declaration: `binding` names `target` (absolute, `::`-joined) in the file's
/// module; `binding == "*"` is a glob import of `target`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Import {
    pub binding: String,
    pub target: String,
}

/// A tokenised file.
#[derive(Debug, Clone)]
pub struct FileTokens {
    /// Path relative to the crate root (`src/dem/contact.rs`).
    pub path: String,
    /// Module path (`crate::dem::contact`).
    pub module: String,
    /// `None`: parsed; `Some(sha256 of the text)` when the file did not parse.
    pub raw: Option<String>,
    pub items: Vec<Item>,
    pub imports: Vec<Import>,
}

/// Module path of a source file: `src/dem/contact.rs` → `crate::dem::contact`, `src/dem/mod.rs` →
/// `crate::dem`, `src/lib.rs` → `crate`.
pub fn module_of(path: &str) -> String {
    let p = path.strip_prefix("src/").unwrap_or(path);
    let p = p.strip_suffix(".rs").unwrap_or(p);
    let mut segs: Vec<&str> = p.split('/').collect();
    if matches!(segs.last(), Some(&"mod") | Some(&"lib") | Some(&"main")) {
        segs.pop();
    }
    let mut m = String::from("crate");
    for s in segs {
        m.push_str("::");
        m.push_str(s);
    }
    m
}

fn parent(module: &str) -> &str {
    module.rsplit_once("::").map(|(p, _)| p).unwrap_or(module)
}

/// Punctuation pairs Rust can glue into one token (`a && b` vs `a & &b`): only between these is
/// the spacing kept; elsewhere it is formatting.
const GLUE: &[&str] = &[
    "&&", "&=", "||", "|=", "<<", "<=", "<-", ">>", ">=", "==", "=>", "!=", "+=", "-=", "->", "*=",
    "/=", "%=", "^=", "..", ".=", "::",
];

fn is_doc_attr(toks: &[TokenTree], i: usize) -> Option<usize> {
    // `#` [`!`] `[doc ...]`: returns the number of tokens to skip.
    let TokenTree::Punct(p) = &toks[i] else {
        return None;
    };
    if p.as_char() != '#' {
        return None;
    }
    let mut j = i + 1;
    if let Some(TokenTree::Punct(b)) = toks.get(j) {
        if b.as_char() == '!' {
            j += 1;
        }
    }
    let TokenTree::Group(g) = toks.get(j)? else {
        return None;
    };
    if g.delimiter() != Delimiter::Bracket {
        return None;
    }
    match g.stream().into_iter().next() {
        Some(TokenTree::Ident(id)) if id == "doc" => Some(j + 1 - i),
        _ => None,
    }
}

/// Canonical text of a token stream: one space between tokens, doc attributes dropped.
fn canon(ts: TokenStream, out: &mut String, mentions: &mut BTreeSet<String>) {
    let toks: Vec<TokenTree> = ts.into_iter().collect();
    let mut i = 0;
    while i < toks.len() {
        if let Some(n) = is_doc_attr(&toks, i) {
            i += n;
            continue;
        }
        match &toks[i] {
            TokenTree::Ident(id) => {
                let s = id.to_string();
                out.push_str(&s);
                mentions.insert(s.trim_start_matches("r#").to_string());
            }
            TokenTree::Literal(l) => out.push_str(&l.to_string()),
            TokenTree::Punct(p) => {
                out.push(p.as_char());
                let glued = p.spacing() == Spacing::Joint
                    && match toks.get(i + 1) {
                        Some(TokenTree::Punct(q)) => {
                            GLUE.contains(&format!("{}{}", p.as_char(), q.as_char()).as_str())
                        }
                        _ => p.as_char() == '\'',
                    };
                if glued {
                    i += 1;
                    continue;
                }
            }
            TokenTree::Group(g) => {
                let (o, c) = match g.delimiter() {
                    Delimiter::Parenthesis => ("(", ")"),
                    Delimiter::Brace => ("{", "}"),
                    Delimiter::Bracket => ("[", "]"),
                    Delimiter::None => ("⟦", "⟧"),
                };
                out.push_str(o);
                out.push(' ');
                canon(g.stream(), out, mentions);
                out.push_str(c);
            }
        }
        out.push(' ');
        i += 1;
    }
}

/// Canonical token text of anything `syn` can print, with the identifiers it mentions.
pub fn canonical(t: &impl ToTokens) -> (String, BTreeSet<String>) {
    let mut s = String::new();
    let mut m = BTreeSet::new();
    canon(t.to_token_stream(), &mut s, &mut m);
    (s, m)
}

fn is_cfg_test(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("cfg")
            && matches!(&a.meta, syn::Meta::List(l) if l.tokens.to_string().trim() == "test")
    })
}

fn non_doc_attrs(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| !a.path().is_ident("doc"))
}

/// Drop `#[cfg(test)]` items wherever items are listed (modules, impls, traits).
fn strip_tests(items: &mut Vec<syn::Item>) {
    items.retain(|it| !is_cfg_test(item_attrs(it)));
    for it in items.iter_mut() {
        match it {
            syn::Item::Mod(m) => {
                if let Some((_, inner)) = &mut m.content {
                    strip_tests(inner);
                }
            }
            syn::Item::Impl(i) => i.items.retain(|x| {
                !is_cfg_test(match x {
                    syn::ImplItem::Fn(f) => &f.attrs,
                    syn::ImplItem::Const(c) => &c.attrs,
                    syn::ImplItem::Type(t) => &t.attrs,
                    syn::ImplItem::Macro(m) => &m.attrs,
                    _ => &[],
                })
            }),
            syn::Item::Trait(t) => t.items.retain(|x| {
                !is_cfg_test(match x {
                    syn::TraitItem::Fn(f) => &f.attrs,
                    syn::TraitItem::Const(c) => &c.attrs,
                    syn::TraitItem::Type(t) => &t.attrs,
                    syn::TraitItem::Macro(m) => &m.attrs,
                    _ => &[],
                })
            }),
            _ => {}
        }
    }
}

fn item_attrs(it: &syn::Item) -> &[syn::Attribute] {
    use syn::Item as I;
    match it {
        I::Const(x) => &x.attrs,
        I::Enum(x) => &x.attrs,
        I::ExternCrate(x) => &x.attrs,
        I::Fn(x) => &x.attrs,
        I::ForeignMod(x) => &x.attrs,
        I::Impl(x) => &x.attrs,
        I::Macro(x) => &x.attrs,
        I::Mod(x) => &x.attrs,
        I::Static(x) => &x.attrs,
        I::Struct(x) => &x.attrs,
        I::Trait(x) => &x.attrs,
        I::TraitAlias(x) => &x.attrs,
        I::Type(x) => &x.attrs,
        I::Union(x) => &x.attrs,
        I::Use(x) => &x.attrs,
        _ => &[],
    }
}

fn short(t: &impl ToTokens) -> String {
    let (s, _) = canonical(t);
    let s = s
        .trim()
        .replace(" :: ", "::")
        .replace(" < ", "<")
        .replace(" >", ">");
    if s.chars().count() > 48 {
        format!("{}…", s.chars().take(47).collect::<String>())
    } else {
        s
    }
}

/// (label, defined name, is `macro_rules!`) of an item.
fn describe(it: &syn::Item) -> (String, Option<String>, bool) {
    use syn::Item as I;
    let named = |kind: &str, id: &syn::Ident| (format!("{kind} {id}"), Some(id.to_string()), false);
    match it {
        I::Const(x) if x.ident == "_" => ("const _".into(), None, false),
        I::Const(x) => named("const", &x.ident),
        I::Enum(x) => named("enum", &x.ident),
        I::ExternCrate(x) => {
            let id = x.rename.as_ref().map(|r| &r.1).unwrap_or(&x.ident);
            named("extern crate", id)
        }
        I::Fn(x) => named("fn", &x.sig.ident),
        I::ForeignMod(_) => ("extern block".into(), None, false),
        I::Impl(x) => {
            let tr = x
                .trait_
                .as_ref()
                .map(|(_, p, _)| format!("{} for ", short(p)))
                .unwrap_or_default();
            (format!("impl {tr}{}", short(&*x.self_ty)), None, false)
        }
        I::Macro(x) if x.mac.path.is_ident("macro_rules") => match &x.ident {
            Some(id) => (format!("macro_rules! {id}"), Some(id.to_string()), true),
            None => ("macro_rules!".into(), None, true),
        },
        I::Macro(x) => (format!("{}!", short(&x.mac.path)), None, false),
        I::Mod(x) => named("mod", &x.ident),
        I::Static(x) => named("static", &x.ident),
        I::Struct(x) => named("struct", &x.ident),
        I::Trait(x) => named("trait", &x.ident),
        I::TraitAlias(x) => named("trait", &x.ident),
        I::Type(x) => named("type", &x.ident),
        I::Union(x) => named("union", &x.ident),
        _ => ("item".into(), None, false),
    }
}

/// Flatten a use tree into (binding, written path segments, glob?).
fn flatten(t: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Vec<(String, Vec<String>)>) {
    match t {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten(&p.tree, prefix, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) => {
            if n.ident == "self" {
                let b = prefix.last().cloned().unwrap_or_default();
                out.push((b, prefix.clone()));
            } else {
                let mut p = prefix.clone();
                p.push(n.ident.to_string());
                out.push((n.ident.to_string(), p));
            }
        }
        syn::UseTree::Rename(r) => {
            let mut p = prefix.clone();
            if r.ident != "self" {
                p.push(r.ident.to_string());
            }
            out.push((r.rename.to_string(), p));
        }
        syn::UseTree::Glob(_) => out.push(("*".into(), prefix.clone())),
        syn::UseTree::Group(g) => {
            for t in &g.items {
                flatten(t, prefix, out);
            }
        }
    }
}

/// Absolute form of a written `use` path in `module`. A leading plain identifier is a child module
/// or an item of the file when one of that name exists (`known`), else an external crate.
fn absolute(module: &str, segs: &[String], local: &dyn Fn(&str) -> bool) -> String {
    let mut base = module.to_string();
    let mut rest = segs;
    match segs.first().map(String::as_str) {
        Some("crate") => {
            base = "crate".into();
            rest = &segs[1..];
        }
        Some("self") | Some("super") => {
            while let Some(s) = rest.first() {
                match s.as_str() {
                    "self" => {}
                    "super" => base = parent(&base).to_string(),
                    _ => break,
                }
                rest = &rest[1..];
            }
        }
        Some(first) if local(first) => {}
        _ => return segs.join("::"),
    }
    let mut out = base;
    for s in rest {
        out.push_str("::");
        out.push_str(s);
    }
    out
}

/// Tokenise one file. `modules`: every module path of the crate (to resolve relative imports).
pub fn tokenize(path: &str, text: &str, modules: &BTreeSet<String>) -> FileTokens {
    let module = module_of(path);
    let mut ft = FileTokens {
        path: path.into(),
        module: module.clone(),
        raw: None,
        items: Vec::new(),
        imports: Vec::new(),
    };
    let mut file = match syn::parse_file(text) {
        Ok(f) => f,
        Err(_) => {
            ft.raw = Some(sha_hex(text));
            return ft;
        }
    };
    if is_cfg_test(&file.attrs) {
        return ft;
    }
    strip_tests(&mut file.items);
    for a in &file.attrs {
        if !a.path().is_ident("doc") {
            let (canon, mentions) = canonical(a);
            ft.items.push(Item {
                label: short(a),
                defines: None,
                hash: sha_hex(&canon),
                mentions,
                is_macro: false,
                module_attr: true,
            });
        }
    }
    let defined: BTreeSet<String> = file.items.iter().filter_map(|it| describe(it).1).collect();
    // A relative `use a::b` starts at an item of this file or a child module, else at a crate.
    let local = |s: &str| defined.contains(s) || modules.contains(&format!("{module}::{s}"));
    let mut uses = Vec::new();
    for it in &file.items {
        match it {
            syn::Item::Use(u) => {
                let mut leaves = Vec::new();
                flatten(&u.tree, &mut Vec::new(), &mut leaves);
                for (binding, segs) in leaves {
                    let target = if u.leading_colon.is_some() {
                        segs.join("::")
                    } else {
                        absolute(&module, &segs, &local)
                    };
                    uses.push(Import { binding, target });
                }
                // A conditional (`#[cfg]`) or otherwise attributed import belongs to its module.
                if non_doc_attrs(&u.attrs) {
                    let (canon, mentions) = canonical(u);
                    ft.items.push(Item {
                        label: format!("use {}", short(&u.tree)),
                        defines: None,
                        hash: sha_hex(&canon),
                        mentions,
                        is_macro: false,
                        module_attr: true,
                    });
                }
            }
            syn::Item::Mod(m) if m.content.is_none() && !non_doc_attrs(&m.attrs) => {}
            // An inherent impl is the same code split into one block per member (Rust allows any
            // number of `impl T` blocks): each member is an item, hashed with the block's header
            // (attributes, generics, type, where clause), so splitting a block is not a change.
            syn::Item::Impl(i) if i.trait_.is_none() && !i.items.is_empty() => {
                let (head, _, _) = describe(it);
                for member in &i.items {
                    let mut one = i.clone();
                    one.items = vec![member.clone()];
                    let (canon, mentions) = canonical(&one);
                    let name = match member {
                        syn::ImplItem::Fn(f) => format!("fn {}", f.sig.ident),
                        syn::ImplItem::Const(c) => format!("const {}", c.ident),
                        syn::ImplItem::Type(t) => format!("type {}", t.ident),
                        _ => "item".into(),
                    };
                    ft.items.push(Item {
                        label: format!("{head}: {name}"),
                        defines: None,
                        hash: sha_hex(&canon),
                        mentions,
                        is_macro: false,
                        module_attr: false,
                    });
                }
            }
            _ => {
                let (label, defines, is_macro) = describe(it);
                let (canon, mentions) = canonical(it);
                ft.items.push(Item {
                    label,
                    defines,
                    hash: sha_hex(&canon),
                    mentions,
                    is_macro,
                    module_attr: false,
                });
            }
        }
    }
    uses.sort();
    uses.dedup();
    ft.imports = uses;
    ft
}

/// Names every Rust module sees without importing them (the std prelude, primitive types,
/// built-in crates): a set name equal to one of them means different things in a module that
/// imports it and one that does not.
#[rustfmt::skip]
const PRELUDE: &[&str] = &[
    "Copy", "Send", "Sized", "Sync", "Unpin", "Drop", "Fn", "FnMut", "FnOnce", "drop", "Box",
    "ToOwned", "Clone", "PartialEq", "PartialOrd", "Eq", "Ord", "AsRef", "AsMut", "Into", "From",
    "Default", "Iterator", "Extend", "IntoIterator", "DoubleEndedIterator", "ExactSizeIterator",
    "Option", "Some", "None", "Result", "Ok", "Err", "String", "ToString", "Vec", "TryFrom",
    "TryInto", "FromIterator", "Debug", "Hash", "bool", "char", "str", "f32", "f64", "i8", "i16",
    "i32", "i64", "i128", "isize", "u8", "u16", "u32", "u64", "u128", "usize", "std", "core",
    "alloc", "Self", "self", "super", "crate",
];

/// What one file contributes to a set fingerprint (the lines hashed, with labels for messages).
#[derive(Debug, Clone, Default)]
pub struct Contribution {
    /// (id, token hash, label): `id` is the token hash of a free item and the hash of
    /// `module ‖ token hash` of one bound to its module.
    pub items: Vec<(String, String, String)>,
    /// Imports that count, as `binding=target` (free) or `module|binding=target` (bound).
    pub imports: Vec<String>,
}

impl Contribution {
    /// The per-item records kept in the binary and in `meta.json`: `"id token label"` with
    /// 12-hex-digit hashes.
    pub fn entries(&self) -> Vec<String> {
        self.items
            .iter()
            .map(|(id, tok, label)| format!("{} {} {label}", &id[..12], &tok[..12]))
            .collect()
    }
    /// Hash of what the file contributes (order-free): it differs iff the file's contribution does.
    pub fn tokens_hash(&self) -> String {
        let mut lines: Vec<&str> = self.items.iter().map(|i| i.0.as_str()).collect();
        lines.extend(self.imports.iter().map(String::as_str));
        lines.sort();
        sha_hex(&lines.join("\n"))[..16].to_string()
    }
}

/// A set fingerprint and what each member file contributed.
#[derive(Debug, Clone)]
pub struct SetPrint {
    pub fingerprint: String,
    /// Per member path.
    pub files: BTreeMap<String, Contribution>,
    /// Names bound to their module because of an ambiguity, with why (for docs and debugging).
    pub ambiguous: BTreeMap<String, String>,
}

/// What the names of a set mean: the modules defining each name, and what each member imports.
struct SetNames<'a> {
    set_modules: BTreeSet<&'a str>,
    /// Name → modules defining it (file modules define their own name in the parent).
    defs: BTreeMap<&'a str, BTreeSet<String>>,
    imports_of: BTreeMap<&'a str, &'a Vec<Import>>,
}

impl<'a> SetNames<'a> {
    fn new(files: &[&'a FileTokens]) -> Self {
        let mut defs: BTreeMap<&str, BTreeSet<String>> = BTreeMap::new();
        for f in files {
            for it in &f.items {
                if let Some(n) = &it.defines {
                    defs.entry(n).or_default().insert(f.module.clone());
                }
            }
            if let Some((p, n)) = f.module.rsplit_once("::") {
                defs.entry(n).or_default().insert(p.to_string());
            }
        }
        SetNames {
            set_modules: files.iter().map(|f| f.module.as_str()).collect(),
            defs,
            imports_of: files
                .iter()
                .map(|f| (f.module.as_str(), &f.imports))
                .collect(),
        }
    }

    fn def_in(&self, module: &str, name: &str) -> bool {
        self.defs.get(name).is_some_and(|m| m.contains(module))
    }

    /// Meaning of an import target: the set item it names (through re-exports of set modules),
    /// else the path itself.
    fn meaning(&self, target: &str) -> String {
        let mut t = target.to_string();
        for _ in 0..8 {
            let Some((p, n)) = t.rsplit_once("::") else {
                break;
            };
            if self.set_modules.contains(p) {
                if self.def_in(p, n) {
                    return format!("def {p}::{n}");
                }
                if let Some(i) = self.imports_of[p].iter().find(|i| i.binding == n) {
                    t = i.target.clone();
                    continue;
                }
            } else if self.def_in(p, n) {
                // A file module of the set (its parent file is not a member).
                return format!("def {p}::{n}");
            }
            break;
        }
        format!("path {t}")
    }
}

/// (ambiguous names: name → why, opaque modules: module → why): what binds items to their files.
type Ambiguity = (BTreeMap<String, String>, BTreeMap<String, String>);

/// The names with two meanings in the set or also a prelude name, and the modules made opaque by
/// a glob import from outside the set.
fn ambiguity(files: &[&FileTokens], names: &SetNames) -> Ambiguity {
    let mut meanings: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (n, ms) in &names.defs {
        for m in ms {
            meanings
                .entry(n.to_string())
                .or_default()
                .insert(format!("def {m}::{n}"));
        }
    }
    let mut opaque: BTreeMap<String, String> = BTreeMap::new();
    for f in files {
        for i in &f.imports {
            if i.binding == "*" {
                if !names.set_modules.contains(i.target.as_str()) {
                    opaque.insert(f.module.clone(), format!("glob import of {}", i.target));
                }
            } else if i.binding != "_" {
                meanings
                    .entry(i.binding.clone())
                    .or_default()
                    .insert(names.meaning(&i.target));
            }
        }
    }
    let mut ambiguous: BTreeMap<String, String> = BTreeMap::new();
    for (n, ms) in &meanings {
        if ms.len() > 1 {
            let list: Vec<&str> = ms.iter().map(String::as_str).collect();
            ambiguous.insert(n.clone(), list.join(", "));
        } else if PRELUDE.contains(&n.as_str()) {
            ambiguous.insert(n.clone(), "also a prelude name".into());
        }
    }
    (ambiguous, opaque)
}

/// Widens the opaque modules: a file importing a name that means something else elsewhere in
/// the set (the import may be a trait, whose methods its items call without naming it), then,
/// until none is added, a file with a glob import of an opaque set module.
fn spread_opacity(
    files: &[&FileTokens],
    ambiguous: &BTreeMap<String, String>,
    opaque: &mut BTreeMap<String, String>,
) {
    for f in files {
        if let Some(i) = f
            .imports
            .iter()
            .find(|i| ambiguous.contains_key(&i.binding))
        {
            opaque
                .entry(f.module.clone())
                .or_insert_with(|| format!("imports `{}`, ambiguous in the set", i.binding));
        }
    }
    loop {
        let mut grew = false;
        for f in files {
            if opaque.contains_key(&f.module) {
                continue;
            }
            if let Some(i) = f
                .imports
                .iter()
                .find(|i| i.binding == "*" && opaque.contains_key(&i.target))
            {
                opaque.insert(f.module.clone(), format!("glob import of {}", i.target));
                grew = true;
            }
        }
        if !grew {
            break;
        }
    }
}

/// What each member contributes, and the lines the fingerprint hashes (unsorted): an item is
/// bound to its module if the module is opaque, it is a module attribute or it touches an
/// ambiguous name (also through the set macros it invokes); an import counts once per set.
fn contributions(
    files: &[&FileTokens],
    names: &SetNames,
    (ambiguous, opaque): (&BTreeMap<String, String>, &BTreeMap<String, String>),
) -> (Vec<String>, BTreeMap<String, Contribution>) {
    // Mentions through set macros: an item invoking `m!` mentions what `m` mentions.
    let macro_mentions: BTreeMap<&str, &BTreeSet<String>> = files
        .iter()
        .flat_map(|f| f.items.iter())
        .filter(|it| it.is_macro)
        .filter_map(|it| it.defines.as_deref().map(|d| (d, &it.mentions)))
        .collect();
    let touches_ambiguous = |it: &Item| -> bool {
        let mut seen = BTreeSet::new();
        let mut stack: Vec<&BTreeSet<String>> = vec![&it.mentions];
        while let Some(ms) = stack.pop() {
            for m in ms {
                if ambiguous.contains_key(m) {
                    return true;
                }
                if let Some(mm) = macro_mentions.get(m.as_str()) {
                    if seen.insert(m.clone()) {
                        stack.push(mm);
                    }
                }
            }
        }
        it.defines
            .as_ref()
            .is_some_and(|d| ambiguous.contains_key(d))
    };
    let mut lines: Vec<String> = Vec::new();
    let mut free_imports: BTreeSet<String> = BTreeSet::new();
    let mut out: BTreeMap<String, Contribution> = BTreeMap::new();
    for f in files {
        let c = out.entry(f.path.clone()).or_default();
        if let Some(raw) = &f.raw {
            let line = format!("raw {} {raw}", f.path);
            c.items
                .push((sha_hex(&line), raw.clone(), "(file does not parse)".into()));
            lines.push(line);
            continue;
        }
        let is_opaque = opaque.contains_key(&f.module);
        for it in &f.items {
            let bound = is_opaque || it.module_attr || touches_ambiguous(it);
            let id = if bound {
                let id = sha_hex(&format!("{} {}", f.module, it.hash));
                lines.push(format!("bound {id}"));
                id
            } else {
                lines.push(format!("item {}", it.hash));
                it.hash.clone()
            };
            c.items.push((id, it.hash.clone(), it.label.clone()));
        }
        for i in &f.imports {
            let bound = is_opaque || ambiguous.contains_key(&i.binding) || i.binding == "*";
            let text = format!("{}={}", i.binding, i.target);
            if bound {
                // A glob of a set module brings set names only: it changes no meaning.
                if i.binding == "*" && !is_opaque {
                    continue;
                }
                let line = format!("{}|{text}", f.module);
                lines.push(format!("import-bound {line}"));
                c.imports.push(line);
            } else if i.binding == "_" || !names.meaning(&i.target).starts_with("def ") {
                free_imports.insert(text.clone());
                c.imports.push(text);
            }
            // else: an import of a set item under its own name — implied by the item itself.
        }
    }
    for i in free_imports {
        lines.push(format!("import {i}"));
    }
    (lines, out)
}

/// Fingerprint of a set of tokenised files (see the module doc for the rule).
pub fn set_fingerprint(files: &[&FileTokens]) -> SetPrint {
    let names = SetNames::new(files);
    let (mut ambiguous, mut opaque) = ambiguity(files, &names);
    spread_opacity(files, &ambiguous, &mut opaque);
    let (mut lines, out) = contributions(files, &names, (&ambiguous, &opaque));
    lines.sort();
    let mut h = Sha256::new();
    h.update(SCHEME.as_bytes());
    for l in &lines {
        h.update([0u8]);
        h.update(l.as_bytes());
    }
    let fingerprint = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    for m in opaque.keys() {
        ambiguous.insert(format!("module {m}"), opaque[m].clone());
    }
    SetPrint {
        fingerprint,
        files: out,
        ambiguous,
    }
}
