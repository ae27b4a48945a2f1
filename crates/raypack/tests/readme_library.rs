//! The README's library section shows `doc/library.md` word for word, the file the crate runs
//! as a doctest: the example a reader copies is the one that runs.

#[test]
fn the_readme_shows_the_doctested_library_example() {
    let root = env!("CARGO_MANIFEST_DIR");
    let readme = std::fs::read_to_string(format!("{root}/../../README.md")).expect("README");
    let doc = std::fs::read_to_string(format!("{root}/doc/library.md")).expect("library.md");
    let section = readme
        .split("## As a library")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("a library section");
    assert!(
        section.contains(doc.trim()),
        "README's library section differs from crates/raypack/doc/library.md"
    );
}
