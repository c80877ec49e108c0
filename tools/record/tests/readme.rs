//! The README's channel table is the recorder's channel list (`bdg_record::topics::CHANNELS`),
//! so a channel added, renamed or re-rated without the README fails here.

use std::path::Path;

#[test]
fn the_readme_channel_table_is_the_recorders_channel_list() {
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md");
    let text = std::fs::read_to_string(&readme)
        .unwrap_or_else(|error| panic!("cannot read {}: {error}", readme.display()));
    let table = bdg_record::topics::markdown_table();
    assert!(
        text.contains(&table),
        "README.md lacks the channel table; it must contain exactly:\n{table}"
    );
}
