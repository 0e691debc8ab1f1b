// The .lcm sources the fuzz targets parse: spine's own (spine_msg::LCM_SOURCES, the list
// `spine log` uses) and the lcm-gen test corpus (shared by dynamic_codec and gen_seeds via
// include!).
const CORPUS: &[(&str, &str)] = &[
    (
        "tests/corpus/arrays.lcm",
        include_str!("../../tests/corpus/arrays.lcm"),
    ),
    (
        "tests/corpus/dotted.lcm",
        include_str!("../../tests/corpus/dotted.lcm"),
    ),
    (
        "tests/corpus/nested.lcm",
        include_str!("../../tests/corpus/nested.lcm"),
    ),
    (
        "tests/corpus/nopkg.lcm",
        include_str!("../../tests/corpus/nopkg.lcm"),
    ),
    (
        "tests/corpus/prims.lcm",
        include_str!("../../tests/corpus/prims.lcm"),
    ),
];

fn sources() -> Vec<(&'static str, &'static str)> {
    spine_msg::LCM_SOURCES
        .iter()
        .chain(CORPUS)
        .copied()
        .collect()
}
