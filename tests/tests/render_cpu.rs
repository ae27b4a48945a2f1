//! The CPU reference renderer: the default Cornell box renders with the expected structure,
//! every shading mode gives finite colours, and outputs are written atomically.

use raypack::bvh::build::BuildConfig;
use raypack::{Prepared, RenderOptions, Shading, render_cpu};
use raypack_testkit::temp_dir;

fn cornell() -> Prepared {
    Prepared::new(
        raypack::scene::load("gen:cornell").expect("built-in scene"),
        &BuildConfig::balanced(),
    )
}

fn opts(shading: Shading) -> RenderOptions {
    RenderOptions {
        width: 64,
        height: 64,
        shading,
        ao_samples: 4,
        ..Default::default()
    }
}

#[test]
fn cornell_box_shading_modes_are_finite_and_distinct() {
    let p = cornell();
    let mut images = Vec::new();
    for s in [Shading::EyeLight, Shading::Lambert, Shading::Ao] {
        let img = render_cpu(&p, &opts(s)).expect("render");
        assert_eq!(img.color.len(), 64 * 64);
        let hit = img.depth.iter().filter(|d| d.is_finite()).count();
        // Looking into the box through its open side: nearly every pixel sees a wall.
        assert!(
            hit > 64 * 64 * 9 / 10,
            "{s:?}: only {hit} of 4096 pixels hit the box"
        );
        for (i, c) in img.color.iter().enumerate() {
            assert!(
                c.iter().all(|v| v.is_finite() && *v >= 0.0),
                "{s:?}: pixel {i} = {c:?}"
            );
        }
        images.push(img);
    }
    // Lambert with shadows differs from eye light; AO differs from both.
    assert!(images[0].rmse(&images[1]).expect("same size") > 1e-3);
    assert!(images[1].rmse(&images[2]).expect("same size") > 1e-3);
}

#[test]
fn left_wall_is_red_and_right_wall_is_green() {
    let p = cornell();
    let img = render_cpu(&p, &opts(Shading::EyeLight)).expect("render");
    let px = |x: u32, y: u32| img.color[(y * 64 + x) as usize];
    let left = px(3, 32);
    let right = px(60, 32);
    assert!(
        left[0] > 2.0 * left[1],
        "left wall should be red, got {left:?}"
    );
    assert!(
        right[1] > 2.0 * right[0],
        "right wall should be green, got {right:?}"
    );
}

#[test]
fn png_and_exr_outputs_are_written_and_never_replace_inputs() {
    let p = cornell();
    let img = render_cpu(&p, &opts(Shading::EyeLight)).expect("render");
    let dir = temp_dir("outputs");
    let png = dir.join("a.png");
    let exr = dir.join("a.exr");
    raypack::output::write_image(&img, &png, &[]).expect("png");
    raypack::output::write_image(&img, &exr, &[]).expect("exr");
    let back = image::open(&png).expect("png readable").to_rgb8();
    assert_eq!(back.dimensions(), (64, 64));
    assert!(std::fs::metadata(&exr).expect("exr exists").len() > 64 * 64 * 4 * 7 / 4);

    // An output naming an input is refused and the input is untouched.
    let input = dir.join("scene.obj");
    std::fs::write(&input, "v 0 0 0\n").expect("write input");
    let err =
        raypack::output::write_image(&img, &dir.join("scene.obj"), std::slice::from_ref(&input));
    assert!(
        matches!(err, Err(raypack::Error::OutputIsInput { .. })),
        "{err:?}"
    );
    assert_eq!(std::fs::read_to_string(&input).expect("read"), "v 0 0 0\n");

    // An unwritable path is an error, and nothing half-written is left behind.
    let err = raypack::output::write_image(&img, &dir.join("missing/sub/a.png"), &[]);
    assert!(matches!(err, Err(raypack::Error::Output { .. })), "{err:?}");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .expect("read dir")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let err = raypack::output::write_image(&img, &dir.join("a.jpg"), &[]);
    assert!(matches!(err, Err(raypack::Error::Output { .. })), "{err:?}");
}
