//! Scene files: the README's example parses; bad input gives one clear error naming it.

use std::path::Path;

use gigavoxels::scene::load::{SceneError, build_scene, load_scene, parse_scene};
use gigavoxels::scene::{ProducerDesc, builtin};

fn readme_example() -> String {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let start = readme.find("```ron\n").expect("README has a RON example") + 7;
    let end = start + readme[start..].find("```").unwrap();
    readme[start..end].to_string()
}

#[test]
fn the_readme_example_parses_into_every_producer() {
    let desc = parse_scene(&readme_example(), Path::new("readme.ron")).expect("README example parses");
    assert_eq!(desc.volumes.len(), 6);
    assert!(matches!(desc.volumes[0].producer, ProducerDesc::Menger(_)));
    assert!(matches!(desc.volumes[1].producer, ProducerDesc::Noise(_)));
    assert!(matches!(desc.volumes[2].producer, ProducerDesc::Shape(_)));
    assert!(matches!(desc.volumes[4].producer, ProducerDesc::File(ref f) if f.raw.is_some()));
    assert!(matches!(desc.volumes[5].producer, ProducerDesc::Store(ref s) if s.path.ends_with("scan.zarr")));
    assert_eq!(desc.volumes[0].rotation_degrees, [0.0, 25.0, 0.0]);
}

#[test]
fn toml_scenes_parse_too() {
    let text = "[camera]\nposition = [0.0, 0.0, 2.0]\n[settings]\nwidth = 32\nheight = 32\n[[volumes]]\nproducer = { menger = { max_level = 1 } }\n";
    let desc = parse_scene(text, Path::new("s.toml")).unwrap();
    let scene = build_scene(desc, Path::new(".")).unwrap();
    assert_eq!(scene.volumes.len(), 1);
    // One instanced brick per level and apron mask (`Menger::apron_mask`): the root's, and
    // level 1's 20 nodes, each next to a different set of removed cubes.
    assert_eq!(scene.volumes[0].tree.bricks.slots(), 21);
}

#[test]
fn every_builtin_scene_builds() {
    for name in builtin::NAMES {
        let mut desc = builtin::scene(name).unwrap();
        desc.settings.width = 32;
        desc.settings.height = 32;
        let scene = build_scene(desc, Path::new(".")).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!scene.volumes.is_empty(), "{name}");
    }
}

#[test]
fn bad_scenes_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("gigavoxels-scenes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    };
    let cases = [
        (write("typo.ron", "(camra: ())"), "camra"),
        (write("broken.ron", "(camera: (position: (1.0, 2.0"), "broken.ron"),
        (write("scene.yaml", "camera: {}"), "unsupported extension"),
        (write("missing.ron", "(volumes: [(producer: file((path: \"nope.nii\")))])"), "nope.nii"),
        (write("bad_n.ron", "(volumes: [(producer: noise((n: 1)))])"), "N = 1"),
        (write("zero_scale.ron", "(volumes: [(scale: (1.0, 0.0, 1.0))])"), "singular"),
        (write("bad_size.ron", "(settings: (width: 0))"), "render size"),
        ("no_such_scene".to_string(), "neither a built-in scene"),
    ];
    for (path, needle) in cases {
        let err = load_scene(&path).err().unwrap_or_else(|| panic!("{path} loaded"));
        let msg = err.to_string();
        assert!(msg.contains(needle), "{path}: `{msg}` does not mention `{needle}`");
        assert!(!matches!(err, SceneError::Io { .. }), "{path}: {msg}");
    }
    // Streaming settings that cannot work are errors of the streaming build, naming the field.
    let cases = [
        ("(streaming: (max_requests: 0), volumes: [()])", "max_requests"),
        ("(streaming: (produce_budget_ms: -1.0), volumes: [()])", "produce_budget_ms"),
        ("(streaming: (pool: (node_tiles: 1, brick_slots: 4)), volumes: [()])", "cannot hold the root"),
    ];
    for (text, needle) in cases {
        let desc = parse_scene(text, Path::new("s.ron")).unwrap();
        let err = gigavoxels::scene::load::stream_scene(&desc, Path::new(".")).err().unwrap_or_else(|| panic!("{text} streamed"));
        assert!(err.to_string().contains(needle), "{text}: `{err}` does not mention `{needle}`");
    }
}
