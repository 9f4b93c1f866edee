//! The documented schema (`crowdspec::lsp::schema`) holds exactly the keys the checker
//! accepts: for each block, an unknown key's diagnostic lists the block's keys, and
//! those must be the table's.

use std::collections::BTreeSet;

use crowdspec::lang::{CompileOptions, compile_str};
use crowdspec::lsp::schema;

const BOGUS: &str = "zzqqxxyy";

/// The keys a diagnostic hint `... takes `a`, `b`` lists.
fn listed(hint: &str) -> BTreeSet<String> {
    let tail = hint.rsplit(" takes ").next().unwrap_or_default();
    tail.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

fn checker_keys(text: &str) -> BTreeSet<String> {
    let d = compile_str("schema.crowd", text, &CompileOptions::default()).unwrap_err();
    let unknown = d
        .iter()
        .find(|x| x.message.starts_with(&format!("unknown key `{BOGUS}`")))
        .unwrap_or_else(|| panic!("no unknown-key diagnostic in:\n{}", d.render(false)));
    listed(unknown.hint.as_deref().unwrap_or_default())
}

fn table_keys(block: &str) -> BTreeSet<String> {
    schema::keys_of(block).map(|d| d.key.to_string()).collect()
}

#[test]
fn every_block_documents_exactly_the_checkers_keys() {
    let base = crate::lang::scenario_with;
    let bogus = format!("{BOGUS} 1");
    let cases: Vec<(&str, String)> = vec![
        ("scenario", base(&format!("  {bogus}"))),
        (
            "world",
            base("").replace("world {\n", &format!("world {{\n    {bogus}\n")),
        ),
        (
            "corridor",
            base("").replace("corridor { ", &format!("corridor {{ {bogus}; ")),
        ),
        (
            "robot",
            base("").replace("robot {\n", &format!("robot {{\n    {bogus}\n")),
        ),
        (
            "limits",
            base("").replace(
                "robot {\n",
                &format!("robot {{\n    limits {{ {bogus} }}\n"),
            ),
        ),
        (
            "pedestrian",
            base(&format!(
                "  pedestrian p {{\n    waypoints [(2 m, 0 m), (9 m, 0 m)]\n    {bogus}\n  }}"
            )),
        ),
        (
            "replay",
            base(&format!(
                "  replay r {{\n    source file(\"x.txt\", dt: 0.4 s)\n    {bogus}\n  }}"
            )),
        ),
        (
            "social_force",
            base(&format!(
                "  pedestrian p {{\n    waypoints [(2 m, 0 m), (9 m, 0 m)]\n    behavior social_force {{ {bogus} }}\n  }}"
            )),
        ),
        (
            "orca",
            base(&format!(
                "  pedestrian p {{\n    waypoints [(2 m, 0 m), (9 m, 0 m)]\n    behavior orca {{ {bogus} }}\n  }}"
            )),
        ),
        ("noise", base(&format!("  noise n {{ {bogus} }}"))),
        ("predictor", base(&format!("  predictor {{ {bogus} }}"))),
        ("planner", base(&format!("  planner {{ {bogus} }}"))),
        (
            "weights",
            base(&format!("  planner {{ weights {{ {bogus} }} }}")),
        ),
    ];
    for (block, text) in cases {
        assert_eq!(table_keys(block), checker_keys(&text), "block `{block}`");
    }
}

#[test]
fn the_top_level_is_documented() {
    let text = format!("crowdspec 1\n{BOGUS} 1\n");
    let d = compile_str("top.crowd", &text, &CompileOptions::default()).unwrap_err();
    let hint = d.data[0].hint.clone().unwrap_or_default();
    let mut want: BTreeSet<String> = hint
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    want.insert("crowdspec".into());
    assert_eq!(table_keys("file"), want, "{hint}");
}

#[test]
fn every_key_and_name_has_a_signature_that_starts_with_it() {
    for d in schema::KEYS {
        assert!(d.signature.starts_with(d.key), "{d:?}");
        assert!(d.doc.ends_with('.'), "{d:?}");
    }
    for d in schema::NAMES {
        assert!(d.signature.contains(d.name), "{d:?}");
    }
    // every block a key opens is documented
    for d in schema::KEYS {
        if let Some(child) = schema::child_block(d.block, d.key) {
            assert!(schema::keys_of(child).next().is_some(), "{child}");
        }
    }
}

#[test]
fn unit_docs_come_from_the_unit_table() {
    assert_eq!(
        schema::unit_atom_doc("m").as_deref(),
        Some("`m`: a length (m)")
    );
    assert_eq!(
        schema::unit_atom_doc("deg").as_deref(),
        Some("`deg`: an angle (rad or deg); 1 deg = 0.017453 rad")
    );
    assert_eq!(schema::unit_atom_doc("furlong"), None);
    for u in crowdspec::lang::ast::UNIT_NAMES {
        assert!(schema::unit_atom_doc(u).is_some(), "{u}");
    }
}
