//! Prints the signal catalogue as a Markdown table.
fn main() {
    print!("{}", ogr_sim::catalogue_markdown());
}
