use cmar_msgs::{BevMap, Cell, Pose2};

use crate::render::render_topdown;

#[test]
fn topdown_draws_the_house_the_path_and_the_map() {
    let Ok(scene) = crate::fixture_house() else {
        panic!("fixture invalid")
    };
    let path = [
        Pose2::new(1.0, 5.6, 0.0),
        Pose2::new(6.0, 5.6, 0.0),
        Pose2::new(6.5, 7.0, 1.5),
    ];
    let bev = BevMap {
        stamp: 0.0,
        resolution: 0.1,
        origin: [0.0, 0.0],
        width: 40,
        height: 40,
        cells: vec![Cell::Occupied as u8; 1600],
    };
    let img = render_topdown(
        &scene,
        &path,
        &["fridge".to_string()],
        &["mug".to_string()],
        Some(&bev),
    );
    let (lo, hi) = scene.bounds();
    // 40 px per metre plus a half-metre margin on each side.
    assert_eq!(img.width(), ((hi[0] - lo[0] + 1.0) * 40.0).ceil() as u32);
    let red = img.pixels().filter(|p| p.0 == [220, 30, 30]).count();
    assert!(red > 100, "the driven path is drawn ({red} px)");
    let bev_px = img.pixels().filter(|p| p.0 == [130, 130, 150]).count();
    assert!(bev_px > 1000, "the BEV map is drawn ({bev_px} px)");
    let magenta = img.pixels().filter(|p| p.0 == [220, 0, 200]).count();
    assert!(magenta > 10, "the target is highlighted");
    if let Ok(out) = std::env::var("CMAR_SIM_TOPDOWN") {
        img.save(&out).expect("write the picture");
    }
}
